//! Prints end-effector drift and centre-of-mass drift against the number of RK4 sub-steps per period.
//! Run: `cargo run --release -p spacebot-lab --example substep_accuracy`.

use std::ops::ControlFlow;

use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};

fn main() -> Result<(), spacebot_dyn::Error> {
    for set in ParameterSet::ALL {
        let robot = FreeFloatingRobot::new(set.description())?;
        for substeps in [1, 2, 4, 10] {
            let mut prop = Propagator::new(&robot, PropagationConfig { substeps, k_e: 2.0 });
            let mut jac = GeneralizedJacobian::new(&robot);
            let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
            jac.update(&robot, &state)?;
            let x0 = jac.frames().end_effector;
            let com0 = jac.frames().center_of_mass;
            let (mut ee, mut com) = (0.0f64, 0.0f64);
            for step in 0..600 {
                jac.update(&robot, &state)?;
                let sign = if (step / 100) % 2 == 0 { 1.0 } else { -1.0 };
                let v = jac.null_vector()?;
                let phi = JointVector::from_iterator(3, v.iter().map(|c| sign * 10f64.to_radians() * c.signum()));
                prop.step(
                    &robot,
                    &mut state,
                    Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &phi },
                    0.1,
                    |s| {
                        com = com.max((s.frames.center_of_mass - com0).norm());
                        ControlFlow::Continue(())
                    },
                )?;
                ee = ee.max((robot.frames(&state)?.end_effector - x0).norm());
            }
            println!(
                "{:12} substeps {substeps:2}: end-effector excursion {ee:.3e} m, centre of mass drift {com:.3e} m",
                set.name()
            );
        }
    }
    Ok(())
}
