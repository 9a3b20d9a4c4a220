//! Profiling probe: repeated spatial Jacobian updates of spacebot7 (run under perf).
use spacebot_dyn::spatial::{SpatialJacobian, SpatialRobot, SpatialState};

fn main() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/spacebot7.urdf");
    let robot = SpatialRobot::from_urdf(&path, None).unwrap();
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
    let mut jac = SpatialJacobian::new(&robot);
    let mut acc = 0.0;
    for _ in 0..2_000_000 {
        jac.update(&robot, std::hint::black_box(&state)).unwrap();
        acc += jac.null_projector()[(0, 0)];
    }
    println!("{acc}");
}
