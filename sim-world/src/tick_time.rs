//! Times of a run as they are written out: tick k's time is k·dt, and in floating point that
//! product carries noise (6048 × 0.01 = 60.480000000000004). Every time an output holds (the
//! events of `summary.json` and `run.mcap`, the recording's messages, the error samples) is
//! rounded to the decimals of dt (60.48), which is exact for every tick.

/// The decimals a time is written with, from the run's dt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickTime {
    /// The decimals of dt.
    decimals: usize,
    /// 10^decimals.
    scale: f64,
}

/// The most decimals a time keeps: a nanosecond, the resolution of the recording's log times.
const MAX_DECIMALS: i32 = 9;

impl TickTime {
    /// The times of a run of step `dt` (s): with as many decimals as `dt` has (2 for 0.01), or 9
    /// for a step that no fewer write exactly (1/60 s).
    pub fn new(dt: f64) -> TickTime {
        let decimals = (0..MAX_DECIMALS)
            .find(|&k| {
                let scaled = dt * 10f64.powi(k);
                (scaled - scaled.round()).abs() <= 1e-9 * scaled.abs().max(1.0)
            })
            .unwrap_or(MAX_DECIMALS);
        TickTime {
            decimals: decimals as usize,
            scale: 10f64.powi(decimals),
        }
    }

    /// How many decimals a tick's time needs to be written exactly (2 for dt = 0.01), for
    /// outputs that write times with a fixed number of decimals (`trace.csv`).
    pub fn decimals(self) -> usize {
        self.decimals
    }

    /// `t` (s) rounded to the decimals of dt: the nearest number to a tick's exact time.
    pub fn round(self, t: f64) -> f64 {
        (t * self.scale).round() / self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_times_are_written_with_the_decimals_of_dt_without_float_noise() {
        let time = TickTime::new(0.01);
        assert_eq!(6048.0 * 0.01, 60.480000000000004, "the noise this removes");
        assert_eq!(time.round(6048.0 * 0.01).to_string(), "60.48");
        // Every tick of a long run comes out as its decimal time, written as such.
        for tick in (0..100_000u64).step_by(7) {
            let t = time.round(tick as f64 * 0.01);
            assert_eq!(
                t.to_string(),
                format!("{}", tick as f64 / 100.0),
                "tick {tick}"
            );
        }
        assert_eq!(
            TickTime::new(0.001).round(1234.0 * 0.001).to_string(),
            "1.234"
        );
        assert_eq!(TickTime::new(0.5).round(3.0 * 0.5), 1.5);
        assert_eq!(TickTime::new(0.01).decimals(), 2);
        assert_eq!(TickTime::new(0.005).decimals(), 3);
        assert_eq!(TickTime::new(2.0).round(7.0 * 2.0), 14.0);
        // A step with no short decimal form keeps nanoseconds.
        let sixtieth = TickTime::new(1.0 / 60.0);
        assert_eq!(sixtieth.round(6048.0 / 60.0), 100.8);
        assert_eq!(sixtieth.round(1.0 / 60.0), 0.016666667);
    }
}
