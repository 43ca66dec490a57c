//! Linearise `between_pose3` (hand-written) or `between_pose3_autodiff` `REPS` times over the
//! benchmark's 256 pose pairs, for instruction counts that do not drift with the machine:
//!
//!     cargo build --release -p plugin-compass --example linearize_count
//!     valgrind --tool=callgrind target/release/examples/linearize_count hand 0
//!     valgrind --tool=callgrind target/release/examples/linearize_count hand 100
//!     valgrind --tool=callgrind target/release/examples/linearize_count autodiff 100
//!
//! (the instructions per linearisation: the count with 100 reps minus the count with 0, over
//! 25600).

use fg_core::factor::{linearize, Factor};

#[path = "../tests/pairs.rs"]
mod pairs;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(which), Some(reps)) = (
        args.get(1),
        args.get(2).and_then(|r| r.parse::<usize>().ok()),
    ) else {
        eprintln!("usage: linearize_count hand|autodiff REPS");
        std::process::exit(2);
    };
    let cases = pairs::pairs(5, 256);
    let (mut r, mut j) = ([0.0; 6], [0.0; 72]);
    let mut sum = 0.0;
    for _ in 0..reps {
        for (hand, auto, v) in &cases {
            let f: &dyn Factor = if which == "hand" { hand } else { auto };
            if let Err(e) = linearize(f, v, &mut r, &mut j) {
                eprintln!("linearize_count: {e}");
                std::process::exit(1);
            }
            sum += j[0] + r[0];
        }
    }
    println!("{which} {reps}: checksum {sum:.6}");
}
