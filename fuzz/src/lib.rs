//! Shared harness of pilqr's fuzz targets.
//!
//! Every target in `fuzz_targets/` is a thin `fuzz_target!` wrapper around one of these helpers,
//! so adding a target is one file there plus one `[[bin]]` entry in `Cargo.toml`. A panic
//! anywhere — in the parser, in a validated constructor, in an accessor, or in one of the checks
//! below — is a bug.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Feeds `data` to `serde_json` as a `T` (as UTF-8 text when the bytes are valid UTF-8, as raw
/// bytes otherwise). Parse errors are fine: rejecting bad input is the validators' job. When
/// parsing succeeds, the value is exercised with `exercise`, serialised, parsed again and
/// serialised again; the round trip must succeed and give identical JSON (every f64 bit for
/// bit), and the re-parsed value is exercised too.
pub fn json_round_trip<T, F>(data: &[u8], exercise: F)
where
    T: Serialize + DeserializeOwned,
    F: Fn(&T),
{
    let parsed = match std::str::from_utf8(data) {
        Ok(text) => serde_json::from_str::<T>(text),
        Err(_) => serde_json::from_slice::<T>(data),
    };
    let Ok(first) = parsed else { return };
    exercise(&first);
    let text1 = serde_json::to_string(&first).expect("serialising a parsed value failed");
    let second: T = match serde_json::from_str(&text1) {
        Ok(v) => v,
        Err(e) => panic!(
            "the value's own JSON does not parse back: {e}\n  input: {}\n  own JSON: {text1}",
            lossy(data)
        ),
    };
    exercise(&second);
    let text2 = serde_json::to_string(&second).expect("serialising a re-parsed value failed");
    assert!(
        text1 == text2,
        "JSON round trip not identical\n  input: {}\n  first: {text1}\n  second: {text2}",
        lossy(data)
    );
}

/// The input for panic messages (truncated, lossy UTF-8).
fn lossy(data: &[u8]) -> String {
    let s = String::from_utf8_lossy(data);
    if s.len() > 2000 {
        let mut end = 2000;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        format!("{}… ({} bytes)", &s[..end], data.len())
    } else {
        s.into_owned()
    }
}

/// `len` copies of `v` as a column (test vectors for accessors such as `act`).
pub fn filled(len: usize, v: f64) -> faer::Col<f64> {
    faer::Col::from_fn(len, |_| v)
}

/// Reads a small structured problem out of fuzzer bytes: sizes from the first bytes, then
/// numbers two bytes at a time (mostly moderate values, sometimes 0, huge, tiny, NaN or ±∞, so
/// the validators and the numerics both get exercised).
pub struct ByteReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    /// A reader over `data`; once it runs out it yields zeros.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    /// The next byte (0 when exhausted).
    pub fn byte(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    /// A size in `1..=max`.
    pub fn size(&mut self, max: usize) -> usize {
        1 + usize::from(self.byte()) % max
    }

    /// A number: 1 in 64 codes is special (0, NaN, ±∞, 1e300, 1e-300), the rest `i16 / 1000`.
    pub fn number(&mut self) -> f64 {
        let code = u16::from_le_bytes([self.byte(), self.byte()]);
        match code % 64 {
            0 => match (code / 64) % 6 {
                0 => 0.0,
                1 => f64::NAN,
                2 => f64::INFINITY,
                3 => f64::NEG_INFINITY,
                4 => 1e300,
                _ => 1e-300,
            },
            _ => f64::from(code as i16) / 1000.0,
        }
    }

    /// An `rows × cols` matrix of [`number`](Self::number)s.
    pub fn matrix(&mut self, rows: usize, cols: usize) -> faer::Mat<f64> {
        let mut m = faer::Mat::zeros(rows, cols);
        for j in 0..cols {
            for i in 0..rows {
                m[(i, j)] = self.number();
            }
        }
        m
    }

    /// A small KL-LQR problem (`T ≤ 5`, `dX ≤ 3`, `dU ≤ 2`): a policy with covariances
    /// `A Aᵀ + 1e-3 I`, dynamics with process covariances `B Bᵀ`, and a symmetric (possibly
    /// indefinite) cost; `None` when a constructor rejects the numbers.
    pub fn lqr_problem(
        &mut self,
    ) -> Option<(
        lingauss::LinGaussPolicy,
        lingauss::LinGaussDynamics,
        lingauss::QuadraticCost,
    )> {
        let (t_len, dx, du) = (self.size(5), self.size(3), self.size(2));
        let n = dx + du;
        let spd = |r: &mut Self, k: usize, eps: f64| {
            let a = r.matrix(k, k);
            let mut s = &a * a.transpose();
            for i in 0..k {
                s[(i, i)] += eps;
            }
            s
        };
        let policy = lingauss::LinGaussPolicy::new(
            (0..t_len).map(|_| self.matrix(du, dx)).collect(),
            (0..t_len)
                .map(|_| self.matrix(du, 1).col(0).to_owned())
                .collect(),
            (0..t_len).map(|_| spd(self, du, 1e-3)).collect(),
        )
        .ok()?;
        let dynamics = lingauss::LinGaussDynamics::new(
            (0..t_len).map(|_| self.matrix(dx, n)).collect(),
            (0..t_len)
                .map(|_| self.matrix(dx, 1).col(0).to_owned())
                .collect(),
            (0..t_len).map(|_| spd(self, dx, 0.0)).collect(),
            self.matrix(dx, 1).col(0).to_owned(),
            spd(self, dx, 0.0),
        )
        .ok()?;
        let cost = lingauss::QuadraticCost::new(
            (0..t_len).map(|_| self.number()).collect(),
            (0..t_len)
                .map(|_| self.matrix(n, 1).col(0).to_owned())
                .collect(),
            (0..t_len)
                .map(|_| {
                    let a = self.matrix(n, n);
                    faer::Mat::from_fn(n, n, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]))
                })
                .collect(),
        )
        .ok()?;
        Some((policy, dynamics, cost))
    }

    /// Trajectory samples of `N ≤ max_n` samples, `T ≤ 5`, `dX ≤ 3`, `dU ≤ 2` built from the
    /// bytes; `None` when the constructor rejects them (that path is the validators' test).
    pub fn samples(&mut self, max_n: usize) -> Option<lingauss::TrajectorySamples> {
        let (n, t_len, dx, du) = (self.size(max_n), self.size(5), self.size(3), self.size(2));
        let x = (0..n).map(|_| self.matrix(t_len, dx)).collect();
        let u = (0..n).map(|_| self.matrix(t_len, du)).collect();
        lingauss::TrajectorySamples::new(x, u, None, None).ok()
    }
}

/// Checks the invariants every fitted dynamics must satisfy: the sizes of the samples and
/// finite entries everywhere (the validated constructor should guarantee the latter).
pub fn check_dynamics(d: &lingauss::LinGaussDynamics, s: &lingauss::TrajectorySamples) {
    assert_eq!((d.horizon(), d.dx(), d.du()), (s.horizon(), s.dx(), s.du()));
    for t in 0..d.horizon() {
        assert!(d.fm(t).col_iter().all(|c| c.iter().all(|v| v.is_finite())));
        assert!(d
            .dyn_covar(t)
            .col_iter()
            .all(|c| c.iter().all(|v| v.is_finite())));
    }
    assert!(d.x0mu().iter().all(|v| v.is_finite()));
}

/// Checks that every field of a policy returned by a solver is finite.
pub fn check_policy(p: &lingauss::LinGaussPolicy) {
    for t in 0..p.horizon() {
        for m in [p.gain(t), p.covar(t), p.chol(t), p.precision(t)] {
            assert!(
                m.col_iter().all(|c| c.iter().all(|v| v.is_finite())),
                "non-finite policy at t = {t}"
            );
        }
        assert!(
            p.offset(t).iter().all(|v| v.is_finite()),
            "non-finite offset at t = {t}"
        );
    }
}
