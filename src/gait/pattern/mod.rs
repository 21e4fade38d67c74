//! Pattern generation: footsteps, timeline and ZMP reference ([`footsteps`]), the sway
//! compensation trajectory (Eqs. 1-6, [`sway`]), the multi-body ZMP (Eqs. 7, 8,
//! [`zmp`]), the two convergent loops (Eqs. 7-16, [`convergence`]); constant-height
//! planning (Section II, [`constant_height`]) and straight-leg planning (Sections III,
//! IV: [`straight_leg`], [`waist_height`], the knee limiter [`joint_limiter`]), which
//! starts from a constant-height plan; the waist roll of `options.waist_roll`
//! ([`waist_roll`], beyond the paper).
//! The data flows one way: straight leg calls constant height, never the reverse.

pub mod constant_height;
pub mod convergence;
pub mod footsteps;
#[cfg(test)]
mod height_search_tests;
pub mod joint_limiter;
#[cfg(test)]
pub(crate) mod knee_physics_tests;
pub mod straight_leg;
pub mod sway;
pub mod waist_height;
pub mod waist_roll;
#[cfg(test)]
mod waist_roll_tests;
pub mod zmp;
