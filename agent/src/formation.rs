//! Formation shapes: the offsets h_i(t) of a cluster's leaders relative to their target and
//! their rates ḣ_i(t), as used by eqs. (15) and (18); and the slot assignment that every member
//! of a cluster derives identically from the agreed partition.

use std::f64::consts::TAU;

use broker_free_net::geometry::within_reach;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// The shape of a cluster's formation around its target, as written in `agent.formation` (or a
/// target's own `formation`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FormationShape {
    /// A regular n-gon around the target: slot s sits at angle phase + ωt + 2πs/n on a circle of
    /// radius r(t) = radius + ṙ t (held at 0 once a shrinking radius reaches it).
    Polygon {
        /// r(0) (m), > 0.
        radius: f64,
        /// Angle of slot 0 at t = 0 (rad).
        #[serde(default)]
        phase: f64,
        /// ω (rad/s): the formation turns about the target at this rate.
        #[serde(default)]
        rotation_rate: f64,
        /// ṙ (m/s): the formation grows (or shrinks) at this rate.
        #[serde(default)]
        radius_rate: f64,
    },
    /// Slots on a line through the target, `spacing` apart along `heading`, centred on the target
    /// (with an odd number of members the middle slot is the target's own position).
    Line {
        /// Distance between neighbouring slots (m), > 0.
        spacing: f64,
        /// Direction of the line (rad, from the x axis).
        heading: f64,
    },
    /// Explicit offsets from the target (m): slot s uses `offsets[s]`.
    Offsets {
        /// One offset per slot; at least as many as the cluster has members.
        offsets: Vec<[f64; 2]>,
    },
}

/// Leader i's place in its formation at one instant: h_i and ḣ_i of eq. (18).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FormationSlot {
    /// h_i: offset of the slot from the target (m).
    pub h: Vector2<f64>,
    /// ḣ_i: the slot's velocity relative to the target (m/s).
    pub dh: Vector2<f64>,
}

/// Why a formation shape or a slot request cannot be used. A shape may be written in more than
/// one place (`agent.formation`, a target's own `formation`), so messages name the field inside
/// the shape and the caller says where the shape was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormationError {
    /// A number is NaN or infinite.
    #[error("{field} must be a finite number")]
    NotFinite {
        /// The field's name inside the shape.
        field: &'static str,
    },
    /// A length or offset is NaN or beyond
    /// [`MAX_COORDINATE`](broker_free_net::geometry::MAX_COORDINATE).
    #[error("{field} must be a number within ±1e7 m, got {value}")]
    OutOfReach {
        /// The field's name inside the shape.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A size that must be strictly positive is not.
    #[error("{field} must be greater than 0, got {value}")]
    NotPositive {
        /// The field's name inside the shape.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// An explicit formation lists no offsets at all.
    #[error("offsets must list at least one offset")]
    NoOffsets,
    /// An explicit formation has fewer offsets than the cluster has members.
    #[error("offsets lists {offsets} offsets but the cluster has {members} members")]
    NotEnoughOffsets {
        /// Number of offsets given.
        offsets: usize,
        /// Number of leaders in the cluster.
        members: usize,
    },
    /// The slot index is not below the member count.
    #[error("formation slot {slot} does not exist in a cluster of {members} members")]
    NoSuchSlot {
        /// The slot asked for.
        slot: usize,
        /// Number of leaders in the cluster.
        members: usize,
    },
}

impl FormationShape {
    /// Checks the shape's own fields: finite numbers, lengths within ±1e7 m, radius and spacing
    /// > 0, at least one offset.
    pub fn validate(&self) -> Result<(), FormationError> {
        let finite = |field: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(FormationError::NotFinite { field })
            }
        };
        // A length: more than MAX_COORDINATE would put slots beyond every position's reach.
        let length = |field: &'static str, value: f64| {
            if within_reach(&[value]) {
                Ok(())
            } else {
                Err(FormationError::OutOfReach { field, value })
            }
        };
        let positive = |field: &'static str, value: f64| {
            length(field, value)?;
            if value > 0.0 {
                Ok(())
            } else {
                Err(FormationError::NotPositive { field, value })
            }
        };
        match self {
            FormationShape::Polygon {
                radius,
                phase,
                rotation_rate,
                radius_rate,
            } => {
                positive("radius", *radius)?;
                finite("phase", *phase)?;
                finite("rotation_rate", *rotation_rate)?;
                finite("radius_rate", *radius_rate)
            }
            FormationShape::Line { spacing, heading } => {
                positive("spacing", *spacing)?;
                finite("heading", *heading)
            }
            FormationShape::Offsets { offsets } => {
                if offsets.is_empty() {
                    return Err(FormationError::NoOffsets);
                }
                offsets
                    .iter()
                    .flatten()
                    .try_for_each(|&value| length("offsets", value))
            }
        }
    }

    /// h and ḣ of slot `slot` in a cluster of `members` leaders at time `t` (s).
    pub fn slot(
        &self,
        slot: usize,
        members: usize,
        t: f64,
    ) -> Result<FormationSlot, FormationError> {
        if slot >= members {
            return Err(FormationError::NoSuchSlot { slot, members });
        }
        match self {
            FormationShape::Polygon {
                radius,
                phase,
                rotation_rate,
                radius_rate,
            } => {
                let angle = phase + rotation_rate * t + TAU * slot as f64 / members as f64;
                let (radial, tangent) = unit_pair(angle);
                let r = radius + radius_rate * t;
                Ok(if r > 0.0 {
                    FormationSlot {
                        h: radial * r,
                        dh: radial * *radius_rate + tangent * (r * rotation_rate),
                    }
                } else {
                    FormationSlot {
                        h: Vector2::zeros(),
                        dh: Vector2::zeros(),
                    }
                })
            }
            FormationShape::Line { spacing, heading } => {
                let (along, _) = unit_pair(*heading);
                let centred = slot as f64 - (members as f64 - 1.0) / 2.0;
                Ok(FormationSlot {
                    h: along * (centred * spacing),
                    dh: Vector2::zeros(),
                })
            }
            FormationShape::Offsets { offsets } => {
                if offsets.len() < members {
                    return Err(FormationError::NotEnoughOffsets {
                        offsets: offsets.len(),
                        members,
                    });
                }
                let [x, y] = offsets[slot];
                Ok(FormationSlot {
                    h: Vector2::new(x, y),
                    dh: Vector2::zeros(),
                })
            }
        }
    }
}

/// (cos a, sin a) and its left normal (−sin a, cos a).
fn unit_pair(angle: f64) -> (Vector2<f64>, Vector2<f64>) {
    let (s, c) = angle.sin_cos();
    (Vector2::new(c, s), Vector2::new(-s, c))
}

/// The formation slot of `leader_id` in its cluster: its rank among the cluster's member ids in
/// ascending order, or `None` if it is not a member.
///
/// The rank depends only on the set of ids in the cluster, i.e. on the agreed partition (not on
/// the order `members` is listed in, nor on who was heard from), so every member computes the
/// same assignment and no two members claim one slot.
pub fn slot_index(leader_id: u32, members: &[u32]) -> Option<usize> {
    members
        .contains(&leader_id)
        .then(|| members.iter().filter(|&&m| m < leader_id).count())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn polygon(radius: f64, rotation_rate: f64, radius_rate: f64) -> FormationShape {
        FormationShape::Polygon {
            radius,
            phase: 0.0,
            rotation_rate,
            radius_rate,
        }
    }

    #[test]
    fn polygon_slots_are_a_regular_polygon() {
        let shape = polygon(2.0, 0.0, 0.0);
        let hs: Vec<_> = (0..6).map(|s| shape.slot(s, 6, 0.0).unwrap().h).collect();
        for (s, h) in hs.iter().enumerate() {
            assert!((h.norm() - 2.0).abs() < 1e-12);
            // A regular hexagon's side equals its circumradius.
            assert!(((h - hs[(s + 1) % 6]).norm() - 2.0).abs() < 1e-12);
        }
        assert!((hs[0] - Vector2::new(2.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn polygon_rate_is_the_derivative_of_its_slot() {
        let shape = FormationShape::Polygon {
            radius: 1.5,
            phase: 0.3,
            rotation_rate: 0.2,
            radius_rate: 0.05,
        };
        let (t, eps) = (3.0, 1e-6);
        let a = shape.slot(2, 5, t - eps).unwrap().h;
        let b = shape.slot(2, 5, t + eps).unwrap().h;
        let numeric = (b - a) / (2.0 * eps);
        // Central difference: error O(eps^2 * |h'''|) plus rounding O(1e-16 / eps) ~ 1e-10.
        assert!((numeric - shape.slot(2, 5, t).unwrap().dh).norm() < 1e-8);
    }

    #[test]
    fn shrinking_polygon_stops_at_the_target() {
        let s = polygon(1.0, 0.5, -0.5).slot(1, 3, 4.0).unwrap();
        assert_eq!((s.h, s.dh), (Vector2::zeros(), Vector2::zeros()));
    }

    #[test]
    fn line_is_centred_on_the_target() {
        let shape = FormationShape::Line {
            spacing: 1.0,
            heading: std::f64::consts::FRAC_PI_2,
        };
        let sum: Vector2<f64> = (0..4).map(|s| shape.slot(s, 4, 0.0).unwrap().h).sum();
        assert!(sum.norm() < 1e-12);
        assert!((shape.slot(0, 4, 0.0).unwrap().h - Vector2::new(0.0, -1.5)).norm() < 1e-12);
    }

    #[test]
    fn offsets_need_one_per_member() {
        let shape = FormationShape::Offsets {
            offsets: vec![[1.0, 0.0], [0.0, 1.0]],
        };
        assert_eq!(shape.slot(1, 2, 0.0).unwrap().h, Vector2::new(0.0, 1.0));
        assert_eq!(
            shape.slot(0, 3, 0.0),
            Err(FormationError::NotEnoughOffsets {
                offsets: 2,
                members: 3
            })
        );
        assert_eq!(
            shape.slot(2, 2, 0.0),
            Err(FormationError::NoSuchSlot {
                slot: 2,
                members: 2
            })
        );
    }

    #[test]
    fn validation_names_the_field() {
        let msg = polygon(0.0, 0.0, 0.0).validate().unwrap_err().to_string();
        assert_eq!(msg, "radius must be greater than 0, got 0");
        let msg = polygon(1.0, f64::NAN, 0.0)
            .validate()
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("rotation_rate "), "{msg}");
        let line = FormationShape::Line {
            spacing: 1.0,
            heading: f64::INFINITY,
        };
        assert!(line.validate().unwrap_err().to_string().contains("heading"));
        let empty = FormationShape::Offsets { offsets: vec![] };
        assert_eq!(empty.validate(), Err(FormationError::NoOffsets));
        assert_eq!(polygon(1.0, 0.1, 0.0).validate(), Ok(()));
    }

    #[test]
    fn serde_form_is_tagged_and_strict() {
        let shape: FormationShape =
            serde_json::from_str(r#"{"kind": "polygon", "radius": 2.0}"#).unwrap();
        assert_eq!(shape, polygon(2.0, 0.0, 0.0));
        let err = serde_json::from_str::<FormationShape>(
            r#"{"kind": "line", "spacing": 1, "heading": 0, "size": 3}"#,
        )
        .unwrap_err();
        assert!(err.to_string().contains("size"), "{err}");
    }

    #[test]
    fn slot_index_is_the_rank_by_id_whatever_the_listing_order() {
        assert_eq!(slot_index(7, &[3, 7, 12]), Some(1));
        assert_eq!(slot_index(7, &[12, 7, 3]), Some(1));
        assert_eq!(slot_index(3, &[12, 7, 3]), Some(0));
        assert_eq!(slot_index(5, &[12, 7, 3]), None);
        let members = [40, 2, 17, 9];
        let mut slots: Vec<_> = members
            .iter()
            .map(|&id| slot_index(id, &members).unwrap())
            .collect();
        slots.sort_unstable();
        assert_eq!(slots, vec![0, 1, 2, 3]);
    }
}
