//! `skybus aircraft from-jsbsim …`: an aircraft file derived from JSBSim (trim, then
//! FGLinearization), checked as any aircraft file is. Runs as the aircraft service binary's
//! `from-jsbsim` command (`skybus-aircraft from-jsbsim`).

use super::{fail, outln};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Trim a JSBSim model (its Python package), linearize it with JSBSim's FGLinearization and
/// write the lateral model as a skybus aircraft file (checked as any aircraft file is).
#[derive(Parser)]
#[command(name = "skybus aircraft from-jsbsim", version, about)]
pub struct FromJsbsim {
    /// A JSBSim aircraft, e.g. 737, A320, C130.
    #[arg(long)]
    pub model: String,
    #[arg(long, default_value_t = 20000.0)]
    pub altitude_ft: f64,
    /// Calibrated airspeed, kt.
    #[arg(long, default_value_t = 280.0)]
    pub speed_kts: f64,
    #[arg(long)]
    pub out: PathBuf,
}

/// `from-jsbsim ARGS…` (`args` without the program name and the command).
pub fn from_jsbsim_main(args: &[String]) -> ExitCode {
    let a = match FromJsbsim::try_parse_from(
        std::iter::once("skybus aircraft from-jsbsim".to_string()).chain(args.iter().cloned()),
    ) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    from_jsbsim(&a)
}

fn from_jsbsim(a: &FromJsbsim) -> ExitCode {
    use crate::sim::{aircraft::AircraftFile, jsbsim};
    let python = skybus::launch::helper::python();
    let text = match jsbsim::linearize(&python, &a.model, a.altitude_ft, a.speed_kts)
        .and_then(|l| jsbsim::aircraft_file(&l))
    {
        Ok(t) => t,
        Err(e) => return fail(e),
    };
    let file = match AircraftFile::from_toml_str(&text, &a.out.display().to_string()) {
        Ok(f) => f,
        Err(e) => {
            eprintln!(
                "skybus: JSBSim's `{}` does not make a valid lateral model here: {e}",
                a.model
            );
            return ExitCode::from(1);
        }
    };
    if let Err(e) = std::fs::write(&a.out, &text) {
        return fail(format!("{}: {e}", a.out.display()));
    }
    let c = file.coefficients();
    let p =
        crate::sim::aircraft::LinearLateralModel::from_coefficients(&c).characteristic_polynomial();
    outln!(
        "{}: {} — true airspeed {:.1} m/s, pitch {:.2}°; Mx^wx {:.4}, Mx^b {:.4}, My^b {:.4}, My^wy {:.4}, Z^b {:.4}; open loop p^4 + {:.4} p^3 + {:.4} p^2 + {:.4} p + {:.5}",
        a.out.display(),
        file.meta.description,
        file.flight.speed_m_s,
        file.flight.pitch_deg,
        c.mx_omega_x,
        c.mx_beta,
        c.my_beta,
        c.my_omega_y,
        c.z_beta,
        p[1],
        p[2],
        p[3],
        p[4]
    );
    ExitCode::SUCCESS
}
