//! The bias of the Net F/T gateway: the running mean it takes and subtracts.
//!
//! A tare averages the next N converted records while the gateway keeps publishing them with the
//! bias it had before, so the wrench stream never pauses; the record that completes the mean is the
//! first one published with the new bias. The start-up tare (`acquire netft --tare N`) and a tare on
//! command ([`super::control`]) take the same path, so both are logged, published as a trial event and
//! counted alike.

use serde::Serialize;

/// A force (N) and torque (N·m) bias, in the wrench's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Bias {
    /// Force (N), x y z.
    pub force_n: [f64; 3],
    /// Torque (N·m), x y z.
    pub torque_nm: [f64; 3],
}

/// A finished tare: the bias and how many records it averages.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TareResult {
    /// The new bias.
    pub bias: Bias,
    /// Records averaged.
    pub samples: usize,
}

impl TareResult {
    /// The trial-event note: `tare n=N F=[fx,fy,fz] T=[tx,ty,tz]` (N, N·m).
    pub fn note(&self) -> String {
        let (f, t) = (self.bias.force_n, self.bias.torque_nm);
        format!(
            "tare n={} F=[{:.4},{:.4},{:.4}] T=[{:.5},{:.5},{:.5}]",
            self.samples, f[0], f[1], f[2], t[0], t[1], t[2]
        )
    }
}

#[derive(Debug, Clone, Copy)]
struct Running {
    want: usize,
    sum: Bias,
    taken: usize,
}

/// The bias the gateway subtracts, and the tare being taken, if any.
#[derive(Debug, Default)]
pub(crate) struct Tare {
    /// Read and restored by the control server, which rolls back a tare it cannot report.
    pub(super) bias: Bias,
    running: Option<Running>,
}

impl Tare {
    /// Starts averaging the next `samples` records; `false` if a tare is already running or
    /// `samples` is 0.
    pub(crate) fn start(&mut self, samples: usize) -> bool {
        if self.running.is_some() || samples == 0 {
            return false;
        }
        self.running = Some(Running {
            want: samples,
            sum: Bias::default(),
            taken: 0,
        });
        true
    }

    /// Drops the running tare; the bias stays what it was.
    pub(crate) fn cancel(&mut self) {
        self.running = None;
    }

    /// Whether a tare is being taken.
    pub(crate) fn is_running(&self) -> bool {
        self.running.is_some()
    }

    /// Whether the next record completes the running tare.
    pub(crate) fn completes_with_next(&self) -> bool {
        self.running.is_some_and(|r| r.taken + 1 >= r.want)
    }

    /// Takes one converted record (N, N·m) into a running tare and returns it with the bias
    /// subtracted, and the tare if this record completed it.
    pub(crate) fn apply(
        &mut self,
        force_n: [f64; 3],
        torque_nm: [f64; 3],
    ) -> ([f64; 3], [f64; 3], Option<TareResult>) {
        let mut done = None;
        if let Some(r) = &mut self.running {
            for i in 0..3 {
                r.sum.force_n[i] += force_n[i];
                r.sum.torque_nm[i] += torque_nm[i];
            }
            r.taken += 1;
            if r.taken >= r.want {
                let n = r.taken as f64;
                self.bias = Bias {
                    force_n: r.sum.force_n.map(|v| v / n),
                    torque_nm: r.sum.torque_nm.map(|v| v / n),
                };
                done = Some(TareResult {
                    bias: self.bias,
                    samples: r.taken,
                });
                self.running = None;
            }
        }
        let b = self.bias;
        (
            std::array::from_fn(|i| force_n[i] - b.force_n[i]),
            std::array::from_fn(|i| torque_nm[i] - b.torque_nm[i]),
            done,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tare_keeps_the_old_bias_until_its_mean_is_complete() {
        let mut tare = Tare::default();
        assert!(!tare.start(0));
        assert!(tare.start(2));
        assert!(!tare.start(3), "one tare at a time");
        let (f, _, done) = tare.apply([1.0, 2.0, 3.0], [0.1; 3]);
        assert_eq!((f, done), ([1.0, 2.0, 3.0], None), "no bias yet");
        let (f, t, done) = tare.apply([3.0, 2.0, 3.0], [0.3; 3]);
        let done = done.unwrap();
        assert_eq!(done.samples, 2);
        assert_eq!(done.bias.force_n, [2.0, 2.0, 3.0]);
        assert_eq!(
            f,
            [1.0, 0.0, 0.0],
            "the completing record has the new bias removed"
        );
        assert!((t[0] - 0.1).abs() < 1e-12);
        assert_eq!(
            done.note(),
            "tare n=2 F=[2.0000,2.0000,3.0000] T=[0.20000,0.20000,0.20000]"
        );

        // A second tare: the first bias applies while it runs; a cancelled one changes nothing.
        assert!(tare.start(1));
        tare.cancel();
        let (f, _, done) = tare.apply([2.0, 2.0, 3.0], [0.2; 3]);
        assert_eq!((f, done), ([0.0; 3], None));
        assert!(tare.start(3));
        let (f, _, _) = tare.apply([5.0, 2.0, 3.0], [0.2; 3]);
        assert_eq!(f, [3.0, 0.0, 0.0]);
    }
}
