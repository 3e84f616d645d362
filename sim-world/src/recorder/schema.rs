//! The JSON Schemas of the channels, written inline (no `$ref`) as Foxglove's own are.

use serde_json::{Value, json};

fn typed(kind: &str) -> Value {
    json!({ "type": kind })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn object(title: &str, properties: Value) -> Value {
    json!({ "title": title, "type": "object", "properties": properties })
}

fn time(title: &str) -> Value {
    object(
        title,
        json!({ "sec": typed("integer"), "nsec": typed("integer") }),
    )
}

fn fields(title: &str, names: &[&str], kind: &str) -> Value {
    let properties: serde_json::Map<String, Value> =
        names.iter().map(|n| (n.to_string(), typed(kind))).collect();
    object(title, Value::Object(properties))
}

fn pose() -> Value {
    object(
        "foxglove.Pose",
        json!({
            "position": fields("foxglove.Vector3", &["x", "y", "z"], "number"),
            "orientation": fields("foxglove.Quaternion", &["x", "y", "z", "w"], "number"),
        }),
    )
}

fn color() -> Value {
    fields("foxglove.Color", &["r", "g", "b", "a"], "number")
}

fn per_robot(title: &str, row: Value) -> Value {
    object(
        title,
        json!({ "tick": typed("integer"), "t": typed("number"), "robots": array(row) }),
    )
}

pub(super) fn localization() -> Value {
    object(
        "corral.Localization",
        json!({
            "tick": typed("integer"),
            "t": typed("number"),
            "positions": array(array(typed("number"))),
            "stopped": array(typed("boolean")),
        }),
    )
}

pub(super) fn controls() -> Value {
    let pair = || array(typed("number"));
    let row = object(
        "corral.Control",
        json!({
            "id": typed("integer"),
            "u": pair(),
            "error": pair(),
            "coupling": typed("number"),
            "cluster": typed("integer"),
            "evolution": typed("integer"),
            "stamp": typed("number"),
            "h": pair(),
            "flags": typed("integer"),
            "gain": typed("number"),
            "weight": typed("number"),
        }),
    );
    per_robot("corral.Controls", row)
}

pub(super) fn errors() -> Value {
    let effort = || {
        let names = [
            "robots",
            "mean_speed",
            "max_speed",
            "saturated",
            "reversals",
        ];
        fields("corral.Effort", &names, "number")
    };
    let maybe = || json!({ "type": ["number", "null"] });
    object(
        "corral.Errors",
        json!({
            "t": typed("number"),
            "formation": maybe(),
            "slot": maybe(),
            "containment": maybe(),
            "effort": object(
                "corral.TeamEffort",
                json!({ "leaders": effort(), "followers": effort() }),
            ),
        }),
    )
}

pub(super) fn link() -> Value {
    let counts = [
        "offered",
        "delivered",
        "dropped",
        "duplicated",
        "congested",
        "in_flight",
    ];
    let rejects = ["malformed", "from_the_future", "no_link", "partitioned"];
    let names: Vec<&str> = (std::iter::once("id").chain(counts).chain(rejects)).collect();
    let mut row = fields("corral.LinkCounts", &names, "integer");
    // Only on a run whose GRAPE messages have links of their own (`[net.link.grape]`).
    row["properties"]["grape"] = fields("corral.GrapeLinkCounts", &counts, "integer");
    per_robot("corral.Link", row)
}

pub(super) fn event() -> Value {
    object(
        "corral.Event",
        json!({
            "t": typed("number"),
            "kind": typed("string"),
            "robot": typed("integer"),
            "detail": typed("string"),
        }),
    )
}

pub(super) fn scene_update() -> Value {
    let unused = || array(object("unused", json!({})));
    let point = fields("foxglove.Point3", &["x", "y", "z"], "number");
    let sphere = object(
        "foxglove.SpherePrimitive",
        json!({
            "pose": pose(),
            "size": fields("foxglove.Vector3", &["x", "y", "z"], "number"),
            "color": color(),
        }),
    );
    let line = object(
        "foxglove.LinePrimitive",
        json!({
            "type": typed("integer"),
            "pose": pose(),
            "thickness": typed("number"),
            "scale_invariant": typed("boolean"),
            "points": array(point),
            "color": color(),
            "colors": array(color()),
            "indices": array(typed("integer")),
        }),
    );
    let text = object(
        "foxglove.TextPrimitive",
        json!({
            "pose": pose(),
            "billboard": typed("boolean"),
            "font_size": typed("number"),
            "scale_invariant": typed("boolean"),
            "color": color(),
            "text": typed("string"),
        }),
    );
    let entity = object(
        "foxglove.SceneEntity",
        json!({
            "timestamp": time("time"),
            "frame_id": typed("string"),
            "id": typed("string"),
            "lifetime": time("duration"),
            "frame_locked": typed("boolean"),
            "metadata": array(fields("foxglove.KeyValuePair", &["key", "value"], "string")),
            "arrows": unused(),
            "cubes": unused(),
            "spheres": array(sphere),
            "cylinders": unused(),
            "lines": array(line),
            "triangles": unused(),
            "texts": array(text),
            "models": unused(),
        }),
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        json!({ "timestamp": time("time"), "type": typed("integer"), "id": typed("string") }),
    );
    object(
        "foxglove.SceneUpdate",
        json!({ "deletions": array(deletion), "entities": array(entity) }),
    )
}
