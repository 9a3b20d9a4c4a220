//! The learner's random number generator: xoshiro256++ (Blackman and Vigna 2019), whose whole state is
//! four `u64`, so that a checkpoint can save it and a resumed run draws exactly the numbers the
//! uninterrupted run would have drawn. It implements `rand`'s `TryRng` (hence `Rng` and `RngExt`).

use std::convert::Infallible;

use rand::TryRng;
use serde::{Deserialize, Serialize};

/// xoshiro256++ seeded through SplitMix64 from one `u64`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainRng {
    s: [u64; 4],
}

impl TrainRng {
    /// The generator for `seed` (SplitMix64 expands the seed into the four state words).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Self { s: [next(), next(), next(), next()] }
    }

    /// The state words, for checkpoints.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// A generator continuing from saved state words; `None` for the all-zero state, which
    /// xoshiro cannot leave (a corrupted checkpoint).
    pub fn from_state(s: [u64; 4]) -> Option<Self> {
        if s == [0; 4] { None } else { Some(Self { s }) }
    }

    fn next(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// A standard normal sample (Box-Muller, one of the pair), f32.
    pub fn standard_normal(&mut self) -> f32 {
        use rand::RngExt;
        let u1: f64 = self.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = self.random_range(0.0..1.0);
        ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
    }
}

impl TryRng for TrainRng {
    type Error = Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok((self.next() >> 32) as u32)
    }

    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        Ok(self.next())
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        for chunk in dst.chunks_mut(8) {
            let bytes = self.next().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_implementation() {
        // Reference xoshiro256++ output for state [1, 2, 3, 4] (the authors' C code):
        // 41943041, 58720359, 3588806011781223, 3591011842654386.
        let mut r = TrainRng::from_state([1, 2, 3, 4]).unwrap();
        let got: Vec<u64> = (0..4).map(|_| r.next()).collect();
        assert_eq!(got, vec![41943041, 58720359, 3588806011781223, 3591011842654386]);
    }

    #[test]
    fn state_round_trip_continues_the_stream() {
        let mut a = TrainRng::seed_from_u64(7);
        for _ in 0..10 {
            a.next();
        }
        let mut b = TrainRng::from_state(a.state()).unwrap();
        assert_eq!(a.next(), b.next());
        assert!(TrainRng::from_state([0; 4]).is_none());
    }
}
