//! The TOML configs on arbitrary text: setup.toml, run.toml, pipeline.toml
//! and synth.toml give a value or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let p = std::path::Path::new("setup.toml");
    let _ = spaghetti::recording::parse_setup(text, p);
    let _ = spaghetti::recording::parse_run_settings(text, p);
    if let Ok(cfg) = toml::from_str::<spaghetti::config::PipelineConfig>(text) {
        let _ = cfg.validate(p);
    }
    if let Ok(cfg) = toml::from_str::<spaghetti::synth::SynthConfig>(text) {
        let _ = cfg.validate("synth.toml");
    }
});
