//! The `gaitplan` command line (DESIGN 2a).

pub mod plan;
pub mod sweep;
pub mod sweep_roll;
pub mod sweep_zmp;
pub mod table;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "gaitplan",
    version,
    about = "Straight-legged walking pattern planning for biped robots"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP planning service.
    Serve(crate::service::ServeArgs),
    /// Plan offline: metrics JSON on stdout, a human summary on stderr.
    Plan(PlanArgs),
    /// The saving of straight-leg walking against baselines of several knee bends, and
    /// the bend where it reaches zero (with `--roll-limits` or `--zmp-sweeps`, against
    /// the waist roll's limit or the ZMP sweep instead): JSON on stdout, a table on
    /// stderr.
    Sweep(sweep::SweepArgs),
    /// Print the OpenAPI spec that `serve` serves.
    Openapi,
    /// The reference robot gateway: pull a plan's stream, validate it, write it out.
    Gateway(crate::gateway::GatewayArgs),
}

#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Plan request JSON (DESIGN section 2, `PlanRequest`); the default request when absent.
    #[arg(long, value_name = "FILE")]
    pub request: Option<std::path::PathBuf>,
    /// Planning method; overrides the request's.
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Built-in robot name; overrides the request's.
    #[arg(long, value_name = "NAME")]
    pub robot: Option<String>,
    /// A robot from URDF instead of a built-in: a `.urdf` file (named by its file stem),
    /// or a `.json` upload body as `POST /api/v1/robots` takes (`{"name", "urdf",
    /// "legs", "foot", "motor", "repair"}`) for what the URDF lacks (the foot, say).
    #[arg(long, value_name = "FILE", conflicts_with = "robot")]
    pub robot_urdf: Option<std::path::PathBuf>,
    /// Write the trajectory here: `.csv` or `.json` by the extension.
    #[arg(long, value_name = "OUT.csv|OUT.json")]
    pub trajectory: Option<std::path::PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    #[value(name = "straight_leg")]
    StraightLeg,
    #[value(name = "constant_height")]
    ConstantHeight,
}
