//! `setup.toml` and `run.toml`: parsed into the types of [`super::format`],
//! and the rig constants checked (positive where they must be, an exposure
//! no longer than the frame period, a front and a mirror view with their
//! nozzles inside their ROIs).

use std::path::Path;

use serde::de::DeserializeOwned;

use super::format::{RunSettings, Setup};
use super::{invalid, io, RecordingError};

/// Parse a TOML file into `T`, whose structs refuse keys they do not know:
/// every mistake is refused with its line, its key and how to put it
/// right ([`crate::toml_file`]). The vector is for warnings (none today).
pub(super) fn read_toml<T: DeserializeOwned>(
    path: &Path,
) -> Result<(T, Vec<String>), RecordingError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    parse_toml(&text, path)
}

/// [`read_toml`] on text; `path` names it in errors.
fn parse_toml<T: DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<(T, Vec<String>), RecordingError> {
    let value = crate::toml_file::parse(text).map_err(|e| invalid(path, e.to_string()))?;
    Ok((value, Vec::new()))
}

/// An exposure longer than the frame period by at most this fraction is a
/// full period written rounded (0.0166667 s at 60 fps).
const EXPOSURE_ROUNDING: f64 = 1e-3;

/// Check the rig constants: positive where they must be, an exposure no
/// longer than the frame period (a rounded full period is taken as one,
/// with a warning in `warnings`).
pub(super) fn validate_setup(
    path: &Path,
    s: &mut Setup,
    warnings: &mut Vec<String>,
) -> Result<(), RecordingError> {
    let positive = [
        ("wire.diameter_mm", s.wire.diameter_mm),
        ("wire.bending_rigidity_n_mm2", s.wire.bending_rigidity_n_mm2),
        ("wire.extrusion_length_mm", s.wire.extrusion_length_mm),
        ("camera.fps", s.camera.fps),
        ("camera.exposure_s", s.camera.exposure()),
        ("daq.rate_hz", s.daq.rate_hz),
        ("daq.load_n_per_count", s.daq.load_n_per_count),
        ("fluid.viscosity_pa_s", s.fluid.viscosity_pa_s),
        ("fluid.density_kg_m3", s.fluid.density_kg_m3),
    ];
    for (key, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(invalid(
                path,
                format!("`{key}` = {value}: must be a positive number"),
            ));
        }
    }
    // A wire as thick as a tenth of what is extruded is no slender beam.
    if s.wire.diameter_mm > 0.1 * s.wire.extrusion_length_mm {
        return Err(invalid(
            path,
            format!(
                "`wire.diameter_mm` = {}: must be below a tenth of `wire.extrusion_length_mm` = {} (a slender wire)",
                s.wire.diameter_mm, s.wire.extrusion_length_mm
            ),
        ));
    }
    let rois = s
        .camera
        .view
        .iter()
        .map(|v| (format!("view `{}` roi", v.name), v.roi))
        .chain([("camera.led roi".to_string(), s.camera.led.roi)]);
    for (key, roi) in rois {
        let [_, _, w, h]: [u32; 4] = roi.into();
        if w == 0 || h == 0 {
            return Err(invalid(
                path,
                format!("{key} {roi} is empty: its width and height must be at least 1 px"),
            ));
        }
    }
    let period = 1.0 / s.camera.fps;
    if s.camera.exposure() > period && s.camera.exposure() <= period * (1.0 + EXPOSURE_ROUNDING) {
        warnings.push(format!(
            "setup.toml: camera.exposure_s = {} is the frame period 1 / fps = {period:.9} as written rounded: taken as a full period",
            s.camera.exposure()
        ));
        s.camera.exposure_s = Some(period);
    }
    if s.camera.exposure() > period {
        return Err(invalid(
            path,
            format!(
                "`camera.exposure_s` = {}: longer than the frame period 1 / fps = {} (by more than 0.1 %, so not a rounded full period)",
                s.camera.exposure(),
                1.0 / s.camera.fps
            ),
        ));
    }
    if !(1..=24).contains(&s.daq.bits) {
        return Err(invalid(
            path,
            format!("`daq.bits` = {}: must be 1 to 24", s.daq.bits),
        ));
    }
    let names: Vec<&str> = s.camera.view.iter().map(|v| v.name.as_str()).collect();
    if names != ["front", "mirror"] && names != ["mirror", "front"] {
        return Err(invalid(
            path,
            format!("`camera.view`: expected a `front` and a `mirror` view, found {names:?}"),
        ));
    }
    // Each view is known by its name: from here on the front comes first,
    // whichever order setup.toml lists them in.
    s.camera.view.sort_by_key(|v| v.name != "front");
    for v in &s.camera.view {
        if !(v.mm_per_px.is_finite() && v.mm_per_px > 0.0) {
            return Err(invalid(
                path,
                format!(
                    "view `{}`: `mm_per_px` = {}: must be positive",
                    v.name, v.mm_per_px
                ),
            ));
        }
        let [c0, r0, w, h] = v.roi.to_f64();
        let [c, r] = v.nozzle_px;
        if w < 1.0
            || h < 1.0
            || !(c0 - 0.5 <= c && c <= c0 + w - 0.5 && r0 - 0.5 <= r && r <= r0 + h - 0.5)
        {
            return Err(invalid(
                path,
                format!(
                    "view `{}`: nozzle_px {:?} is not inside its roi {}",
                    v.name, v.nozzle_px, v.roi
                ),
            ));
        }
    }
    Ok(())
}

/// Parse and check the text of a `setup.toml`: the rig constants and the
/// warnings about unknown keys.
pub fn parse_setup(text: &str, path: &Path) -> Result<(Setup, Vec<String>), RecordingError> {
    let (mut setup, mut warnings): (Setup, _) = parse_toml(text, path)?;
    validate_setup(path, &mut setup, &mut warnings)?;
    Ok((setup, warnings))
}

/// Parse the text of a `run.toml`.
pub fn parse_run_settings(
    text: &str,
    path: &Path,
) -> Result<(RunSettings, Vec<String>), RecordingError> {
    parse_toml(text, path)
}
