//! probe
#![allow(missing_docs, unsafe_code, deprecated)]
use std::time::Instant;
fn main() {
    let dir = std::env::args().nth(1).unwrap();
    let mut t = spacebot_rl::Trainer::resume(std::path::Path::new(&dir)).unwrap();
    let (sac, buffer) = t.learner_and_buffer();
    for ftz in [false, true, false] {
        if ftz {
            unsafe { std::arch::x86_64::_mm_setcsr(std::arch::x86_64::_mm_getcsr() | 0x8040) };
        } else {
            unsafe { std::arch::x86_64::_mm_setcsr(std::arch::x86_64::_mm_getcsr() & !0x8040) };
        }
        let s = Instant::now();
        for _ in 0..300 {
            sac.update(buffer).unwrap();
        }
        println!("ftz={ftz}: {:.1} updates/s", 300.0 / s.elapsed().as_secs_f64());
    }
}
