//! JSBSim's model as a skybus aircraft file: the one place where JSBSim's units and axes become
//! the roll paper's.
//!
//! `tools/jsbsim/derive.py` trims a JSBSim model and takes the lateral part of JSBSim's own
//! linearization (`FGLinearization`: states β, φ, p, r; inputs the normalised aileron and rudder
//! commands), its mass, inertia and geometry, the air data, and the surfaces' full deflection and
//! rate (found by stepping the flight-control system). [`aircraft_file`] turns that into the
//! nondimensional derivatives of eq. (13), in the paper's axes:
//!
//! | paper (Russian body axes)            | JSBSim (US body axes)                  |
//! |--------------------------------------|----------------------------------------|
//! | γ, right wing down > 0               | φ (same sign)                          |
//! | ωx, roll rate                        | p (same sign)                          |
//! | ωy, yaw rate, nose left > 0          | −r (r > 0 is nose right)               |
//! | β, wind from the right > 0           | β (same sign)                          |
//! | δa > 0 rolls left (M̄x^δa < 0)        | −(left aileron position): δa_J > 0 rolls right |
//! | δr > 0 yaws nose right (M̄y^δr < 0)   | −(rudder position): δr_J > 0 yaws nose left |
//!
//! Units: ft → m 0.3048, slug/ft³ → kg/m³ 515.379, slug·ft² → kg·m² 1.35582, lbf of weight →
//! kg 0.45359237. The paper's model leaves out the β̇ term in p (sin α ≈ 0.04 for the 737 at
//! 280 kt), which the derivation reports as `dropped_beta_dot_p`.

use serde::Deserialize;

/// What `tools/jsbsim/derive.py` writes.
#[derive(Debug, Clone, Deserialize)]
pub struct Linearization {
    pub model: String,
    pub altitude_ft: f64,
    pub speed_kts: f64,
    pub jsbsim_version: String,
    /// Lateral rows and columns of JSBSim's A, in the order β, φ, p, r.
    pub a: [[f64; 4]; 4],
    /// Rows β, φ, p, r; columns the aileron and rudder commands (normalised, −1…1).
    pub b: [[f64; 2]; 4],
    pub vt_fps: f64,
    pub rho_slug_ft3: f64,
    pub theta_rad: f64,
    pub alpha_rad: f64,
    pub weight_lbs: f64,
    pub ixx_slug_ft2: f64,
    pub izz_slug_ft2: f64,
    pub wing_area_ft2: f64,
    pub span_ft: f64,
    pub aileron_max_rad: f64,
    pub aileron_rate_rad_s: f64,
    pub rudder_max_rad: f64,
    pub rudder_rate_rad_s: f64,
}

/// The derivation script, shipped inside the binary so it works from any directory.
pub const DERIVE_PY: &str = include_str!("../../../../tools/jsbsim/derive.py");
/// The trim it shares with the other JSBSim tools.
pub const TRIM_PY: &str = include_str!("../../../../tools/jsbsim/jsbsim_trim.py");

/// Trims and linearizes JSBSim's `model` with `python`, by the shipped script. Says how to
/// install JSBSim when that Python does not have it.
pub fn linearize(
    python: &std::path::Path,
    model: &str,
    altitude_ft: f64,
    speed_kts: f64,
) -> Result<Linearization, String> {
    let has = std::process::Command::new(python)
        .args(["-c", "import jsbsim"])
        .output()
        .map_err(|e| {
            format!(
                "cannot run `{}`: {e}; set SKYBUS_PYTHON to a Python 3 with JSBSim",
                python.display()
            )
        })?;
    if !has.status.success() {
        return Err(format!(
            "JSBSim is not installed for `{}`: install it with `{} -m pip install jsbsim==1.3.3` (or set SKYBUS_PYTHON to a Python that has it)",
            python.display(),
            python.display()
        ));
    }
    let dir = std::env::temp_dir().join(format!("skybus-jsbsim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let script = dir.join("derive.py");
    let out = dir.join("linearization.json");
    std::fs::write(&script, DERIVE_PY).map_err(|e| format!("{}: {e}", script.display()))?;
    let trim = dir.join("jsbsim_trim.py");
    std::fs::write(&trim, TRIM_PY).map_err(|e| format!("{}: {e}", trim.display()))?;
    let run = std::process::Command::new(python)
        .arg(&script)
        .args([model, &altitude_ft.to_string(), &speed_kts.to_string()])
        .arg(&out)
        .current_dir(&dir)
        .output()
        .map_err(|e| format!("cannot run `{}`: {e}", python.display()))?;
    let result = if run.status.success() {
        std::fs::read_to_string(&out)
            .map_err(|e| format!("{}: {e}", out.display()))
            .and_then(|t| {
                serde_json::from_str(&t)
                    .map_err(|e| format!("derive.py wrote no linearization: {e}"))
            })
    } else {
        let err = String::from_utf8_lossy(&run.stderr);
        Err(err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("JSBSim failed")
            .to_string())
    };
    let _ = std::fs::remove_dir_all(&dir);
    result
}

const FT: f64 = 0.3048;
const SLUG_FT3: f64 = 515.378_818;
const SLUG_FT2: f64 = 1.355_817_948;
const LB: f64 = 0.453_592_37;

const BETA: usize = 0;
const PHI: usize = 1;
const P: usize = 2;
const R: usize = 3;

/// The aircraft file (TOML text) of a linearization, with a header saying where it came from.
pub fn aircraft_file(l: &Linearization) -> Result<String, String> {
    if l.aileron_max_rad <= 0.0 || l.rudder_max_rad <= 0.0 {
        return Err(format!(
            "`{}`: the aileron or rudder did not move when commanded ({} / {} rad)",
            l.model, l.aileron_max_rad, l.rudder_max_rad
        ));
    }
    let si = SiData::of(l);
    let d = PaperDerivatives::of(l);
    Ok([
        header_comments(l, &d),
        condition_tables(l, &si),
        derivative_tables(&si, &d),
        actuator_table(l),
    ]
    .concat())
}

/// The linearization's air data, mass and geometry in SI units.
struct SiData {
    v: f64,
    rho: f64,
    m: f64,
    s: f64,
    span: f64,
    jx: f64,
    jy: f64,
}

impl SiData {
    /// `l`'s speed, density, mass, wing area, span and inertias, converted from JSBSim's units.
    fn of(l: &Linearization) -> Self {
        Self {
            v: l.vt_fps * FT,
            rho: l.rho_slug_ft3 * SLUG_FT3,
            m: l.weight_lbs * LB,
            s: l.wing_area_ft2 * FT * FT,
            span: l.span_ft * FT,
            jx: l.ixx_slug_ft2 * SLUG_FT2,
            jy: l.izz_slug_ft2 * SLUG_FT2,
        }
    }
}

/// The lateral derivatives, dimensional, in the paper's axes (1/s, 1/s^2).
struct PaperDerivatives {
    mx_beta: f64,
    mx_wx: f64,
    mx_wy: f64,
    mx_da: f64,
    mx_dr: f64,
    my_beta: f64,
    my_wx: f64,
    my_wy: f64,
    my_dr: f64,
    z_beta: f64,
    z_wy: f64,
    z_dr: f64,
}

impl PaperDerivatives {
    /// JSBSim's A and B rows turned into the paper's axes, per radian of full deflection.
    fn of(l: &Linearization) -> Self {
        let (a, b) = (&l.a, &l.b);
        let (da, dr) = (l.aileron_max_rad, l.rudder_max_rad);
        // Dimensional derivatives in the paper's axes (ωy = −r, δa = −δa_J, δr = −δr_J).
        Self {
            mx_beta: a[P][BETA],
            mx_wx: a[P][P],
            mx_wy: -a[P][R],
            mx_da: -b[P][0] / da,
            mx_dr: -b[P][1] / dr,
            my_beta: -a[R][BETA],
            my_wx: -a[R][P],
            my_wy: a[R][R],
            my_dr: b[R][1] / dr,
            z_beta: a[BETA][BETA],
            z_wy: -a[BETA][R] - 1.0,
            z_dr: -b[BETA][1] / dr,
        }
    }
}

/// `x` rounded to 7 significant digits (0 stays 0).
fn round(x: f64) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        let d = 6 - x.abs().log10().floor() as i32;
        let f = 10f64.powi(d);
        (x * f).round() / f
    }
}

/// `x` radians in degrees, rounded as [`round`].
fn deg(x: f64) -> f64 {
    round(x.to_degrees())
}

/// The file's comment header: where it came from, the dimensional derivatives and what the
/// paper's model drops.
fn header_comments(l: &Linearization, d: &PaperDerivatives) -> String {
    let a = &l.a;
    let PaperDerivatives {
        mx_beta,
        mx_wx,
        mx_wy,
        mx_da,
        mx_dr,
        my_beta,
        my_wx,
        my_wy,
        my_dr,
        z_beta,
        z_wy,
        z_dr,
    } = *d;
    format!(
        r#"# Derived from JSBSim {ver}'s `{model}` by `skybus aircraft from-jsbsim` (src/sim/jsbsim.rs):
# JSBSim's own linearization (FGLinearization) at its trim at {alt} ft, {kts} kt calibrated,
# straight and level, converted to the roll paper's axes and nondimensional derivatives, eq. (13).
# Dimensional derivatives (paper's axes, 1/s, 1/s^2):
#   Mx^b {mx_beta:.5} Mx^wx {mx_wx:.5} Mx^wy {mx_wy:.5} Mx^da {mx_da:.5} Mx^dr {mx_dr:.5}
#   My^b {my_beta:.5} My^wx {my_wx:.5} My^wy {my_wy:.5} My^dr {my_dr:.5}
#   Z^b {z_beta:.5} Z^wy {z_wy:.5} Z^dr {z_dr:.5}
# Dropped by the paper's model: the beta-dot term in p, {dropped:.5} (sin alpha at trim), and
# JSBSim's phi-dot term in r, {tan_theta:.5} (the model's Gamma^wy = -tan(theta0) stands for it).

"#,
        ver = l.jsbsim_version,
        model = l.model,
        alt = l.altitude_ft,
        kts = l.speed_kts,
        dropped = a[BETA][P],
        tan_theta = a[PHI][R],
    )
}

/// The `[meta]`, `[flight]` and `[mass]` tables.
fn condition_tables(l: &Linearization, si: &SiData) -> String {
    format!(
        r#"[meta]
name = "jsbsim-{model}"
description = "JSBSim {model} at {alt} ft, {kts} kt calibrated (trimmed, linearized by JSBSim {ver})"
source = "jsbsim:{model}:{alt}ft:{kts}kt"

[flight]
altitude_m = {alt_m}
speed_m_s = {v}
air_density_kg_m3 = {rho}
pitch_deg = {theta}
bank_deg = 0.0

[mass]
mass_kg = {m}
wing_area_m2 = {s}
span_m = {span}
jx_kg_m2 = {jx}
jy_kg_m2 = {jy}

"#,
        ver = l.jsbsim_version,
        model = l.model,
        alt = l.altitude_ft,
        kts = l.speed_kts,
        alt_m = round(l.altitude_ft * FT),
        v = round(si.v),
        rho = round(si.rho),
        theta = deg(l.theta_rad),
        m = round(si.m),
        s = round(si.s),
        span = round(si.span),
        jx = round(si.jx),
        jy = round(si.jy),
    )
}

/// The `[roll]`, `[yaw]` and `[side_force]` tables: the nondimensional derivatives, eq. (13).
fn derivative_tables(si: &SiData, d: &PaperDerivatives) -> String {
    let SiData {
        v,
        rho,
        m,
        s,
        span,
        jx,
        jy,
    } = *si;
    let q = 0.5 * rho * v * v;
    // eq. (13): bar = nondimensional × k.
    let kx = q * s * span / (2.0 * jx);
    let ky = q * s * span / (2.0 * jy);
    let rate = span / (2.0 * v);
    let kz = q * s / (m * v);
    format!(
        r#"[roll]
mx_beta = {nmx_beta}
mx_omega_x = {nmx_wx}
mx_omega_y = {nmx_wy}
mx_aileron = {nmx_da}
mx_rudder = {nmx_dr}

[yaw]
my_beta = {nmy_beta}
my_omega_x = {nmy_wx}
my_omega_y = {nmy_wy}
my_rudder = {nmy_dr}

[side_force]
cz_beta = {ncz_beta}
cz_omega_y = {ncz_wy}
cz_rudder = {ncz_dr}

"#,
        nmx_beta = round(d.mx_beta / kx),
        nmx_wx = round(d.mx_wx / (kx * rate)),
        nmx_wy = round(d.mx_wy / (kx * rate)),
        nmx_da = round(d.mx_da / kx),
        nmx_dr = round(d.mx_dr / kx),
        nmy_beta = round(d.my_beta / ky),
        nmy_wx = round(d.my_wx / (ky * rate)),
        nmy_wy = round(d.my_wy / (ky * rate)),
        nmy_dr = round(d.my_dr / ky),
        ncz_beta = round(d.z_beta / kz),
        ncz_wy = round(d.z_wy / (kz * rate)),
        ncz_dr = round(d.z_dr / kz),
    )
}

/// The `[actuators]` table: full deflections and rates, degrees.
fn actuator_table(l: &Linearization) -> String {
    format!(
        r#"[actuators]
aileron_max_deg = {amax}
aileron_rate_max_deg_s = {arate}
rudder_max_deg = {rmax}
rudder_rate_max_deg_s = {rrate}
"#,
        amax = deg(l.aileron_max_rad),
        arate = deg(l.aileron_rate_rad_s),
        rmax = deg(l.rudder_max_rad),
        rrate = deg(l.rudder_rate_rad_s),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::aircraft::AircraftFile;

    /// JSBSim 1.3.3's 737 at 20 000 ft, 280 kt, as `derive.py` printed it on 2026-12-15.
    fn b737() -> Linearization {
        serde_json::from_str(r#"{"model": "737", "altitude_ft": 20000.0, "speed_kts": 280.0, "jsbsim_version": "1.3.3", "states": ["Beta", "Phi", "P", "R"], "a": [[-0.14768812783566285, 0.05063180708498311, 0.038325147798960096, -0.9992653216467663], [0.0, 0.0, 1.0, 0.038353325156733835], [-6.980547880793425, 1.4308566265391774e-12, -1.422361928722337, 0.5301049964547099], [3.926490575023716, -9.367248343858523e-11, 0.013684230041702316, -1.3649631084195701]], "b": [[0.0, 0.0], [0.0, 0.0], [1.3220891450956025, 0.1980998612058625], [-0.012719527731858042, -0.9912074243317774]], "vt_fps": 632.0600468469269, "rho_slug_ft3": 0.0012672660579406548, "theta_rad": 0.038334536110142384, "alpha_rad": 0.03833453611007062, "weight_lbs": 107000.0, "ixx_slug_ft2": 591572.3456383009, "izz_slug_ft2": 1986235.3649231757, "wing_area_ft2": 1171.0, "span_ft": 94.7, "aileron_max_rad": 0.35, "aileron_rate_rad_s": 42.0, "rudder_max_rad": 0.2758381423919887, "rudder_rate_rad_s": 42.0}"#).unwrap()
    }

    #[test]
    fn the_derived_file_gives_back_jsbsims_dimensional_derivatives_in_the_papers_axes() {
        let l = b737();
        let text = aircraft_file(&l).unwrap();
        let file = AircraftFile::from_toml_str(&text, "737.toml").expect("passes the sign checks");
        let c = file.coefficients();
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-5 * y.abs().max(1e-3);
        // Eq. (13) evaluated on the file returns JSBSim's numbers, with the axis flips.
        assert!(close(c.mx_beta, l.a[P][BETA]), "{}", c.mx_beta);
        assert!(close(c.mx_omega_x, l.a[P][P]));
        assert!(close(c.mx_omega_y, -l.a[P][R]));
        assert!(close(c.my_beta, -l.a[R][BETA]));
        assert!(close(c.my_omega_y, l.a[R][R]));
        assert!(close(c.z_beta, l.a[BETA][BETA]));
        assert!(close(c.mx_aileron, -l.b[P][0] / l.aileron_max_rad));
        assert!(close(c.my_rudder, l.b[R][1] / l.rudder_max_rad));
        // Gravity and kinematics come from the flight condition, and match JSBSim's rows.
        assert!(
            (c.z_gamma - l.a[BETA][PHI]).abs() < 2e-3,
            "{} vs {}",
            c.z_gamma,
            l.a[BETA][PHI]
        );
        assert!((c.gamma_omega_y + l.a[PHI][R]).abs() < 1e-4);
        assert!(text.contains("source = \"jsbsim:737:20000ft:280kt\""));
    }

    #[test]
    fn a_surface_that_does_not_move_is_refused() {
        let mut l = b737();
        l.rudder_max_rad = 0.0;
        assert!(aircraft_file(&l).unwrap_err().contains("did not move"));
    }
}
