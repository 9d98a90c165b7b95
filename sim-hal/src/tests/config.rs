//! Config parsing and validation: every bad field is named in the message.

use crate::{DamperConfig, Excitation, PlantConfig, SimConfig, SimRig};

fn err_of(cfg: &SimConfig) -> String {
    let e = cfg.validate().expect_err("should be rejected").to_string();
    assert_eq!(SimRig::new(cfg).unwrap_err().to_string(), e);
    e
}

#[test]
fn bad_fields_are_named() {
    let d = SimConfig::default();
    let cases: Vec<(SimConfig, &str)> = vec![
        (SimConfig { plant: PlantConfig { mass_kg: -1.0, ..PlantConfig::default() }, ..d.clone() }, "plant.mass_kg"),
        (
            SimConfig { plant: PlantConfig { mass_kg: f64::NAN, ..PlantConfig::default() }, ..d.clone() },
            "plant.mass_kg",
        ),
        (
            SimConfig { plant: PlantConfig { stiffness_n_per_m: 0.0, ..PlantConfig::default() }, ..d.clone() },
            "plant.stiffness_n_per_m",
        ),
        (SimConfig { physics_step_ns: 30_000, ..d.clone() }, "physics_step_ns"),
        (SimConfig { physics_step_ns: 100_000, ..d.clone() }, "physics_step_ns"),
        (SimConfig { physics_step_ns: 0, ..d.clone() }, "physics_step_ns"),
        (SimConfig { period_ns: 0, ..d.clone() }, "period_ns"),
        (
            SimConfig {
                excitation: Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![], dwell_s: 1.0, ramp_s: 0.0 },
                ..d.clone()
            },
            "excitation.freqs_hz",
        ),
        (
            SimConfig { excitation: Excitation::Sine { amplitude_m: 1e-3, freq_hz: 300.0 }, ..d.clone() },
            "excitation.freq_hz",
        ),
        (
            SimConfig { excitation: Excitation::Sine { amplitude_m: f64::NAN, freq_hz: 10.0 }, ..d.clone() },
            "excitation.amplitude_m",
        ),
        (SimConfig { initial_x_rel_m: f64::INFINITY, ..d.clone() }, "initial_x_rel_m"),
        (
            {
                let mut c = d.clone();
                c.damper.set_i_max(-0.1);
                c
            },
            "damper.driver.i_max",
        ),
        (
            {
                let mut c = d.clone();
                c.sensors.daq.bits = 40;
                c
            },
            "sensors.daq.bits",
        ),
        (
            {
                let mut c = d.clone();
                c.sensors.mass_accel.range_g = 0.0;
                c
            },
            "sensors.mass_accel.range_g",
        ),
    ];
    for (cfg, field) in cases {
        let e = err_of(&cfg);
        assert!(e.contains(field), "'{e}' should name {field}");
    }
    // The step message lists valid choices.
    let e = err_of(&SimConfig { physics_step_ns: 30_000, ..d.clone() });
    assert!(e.contains("50000") && e.contains("10 to"), "{e}");
    // Above the frequency limit at a slower control rate.
    let e = err_of(&SimConfig {
        period_ns: 1_000_000,
        excitation: Excitation::Sine { amplitude_m: 1e-3, freq_hz: 130.0 },
        ..d
    });
    assert!(e.contains("freq_hz") && e.contains("125"), "{e}");
}

const EXAMPLE: &str = r#"
period_ns = 500000
physics_step_ns = 25000
seed = 7
initial_x_rel_m = 0.001

[plant]
preset = "test-bed-effective"

[damper]
model = "mr"
c1 = 55.0
field_tau_s = 0.005

[damper.driver]
tau_s = 0.002
i_max = 0.35

[sensors.string_pot]
noise_rms_m = 1e-4

[sensors.daq]
noise_lsb_rms = 1.0

[excitation]
kind = "stepped-sine"
amplitude_m = 0.002
freqs_hz = [5.0, 7.5, 10.0]
dwell_s = 20.0
"#;

#[test]
fn parses_a_toml_example() {
    let cfg: SimConfig = toml::from_str(EXAMPLE).unwrap();
    cfg.validate().unwrap();
    assert_eq!(cfg.physics_step_ns, 25_000);
    assert_eq!(cfg.plant, PlantConfig::preset("test-bed-effective").unwrap());
    let DamperConfig::Mr(m) = &cfg.damper else { panic!("{:?}", cfg.damper) };
    assert_eq!((m.c1, m.c0, m.field_tau_s, m.driver.i_max), (55.0, 40.0, 0.005, 0.35));
    assert_eq!(cfg.sensors.string_pot.noise_rms_m, 1e-4);
    assert_eq!(cfg.sensors.string_pot.range_m, 0.305);
    assert!(!cfg.sensors.ideal);
    assert!(
        matches!(&cfg.excitation, Excitation::SteppedSine { freqs_hz, ramp_s, .. } if freqs_hz.len() == 3 && *ramp_s == 0.0)
    );
    SimRig::new(&cfg).unwrap();
    // A preset with an override, and each model and kind by name.
    let c: SimConfig = toml::from_str("[plant]\npreset = \"heavy-vehicle\"\nmass_kg = 1500.0\n").unwrap();
    assert_eq!((c.plant.mass_kg, c.plant.stiffness_n_per_m), (1500.0, 55_000.0));
    for model in ["ideal", "bouc-wen"] {
        let c: SimConfig = toml::from_str(&format!("[damper]\nmodel = \"{model}\"\n")).unwrap();
        assert_eq!(c.damper.model_name(), model);
    }
    let c: SimConfig =
        toml::from_str("[excitation]\nkind = \"triangle\"\namplitude_m = 0.002\nvelocity_mps = 0.05\n").unwrap();
    c.validate().unwrap();
    let c: SimConfig = toml::from_str("[excitation]\nkind = \"none\"\n").unwrap();
    assert_eq!(c.excitation, Excitation::None);
    let c: SimConfig = toml::from_str("[sensors]\nideal = true\n").unwrap();
    assert!(c.sensors.ideal);
}

#[test]
fn default_round_trips_through_toml() {
    for model in ["ideal", "mr", "bouc-wen"] {
        let cfg = SimConfig { damper: DamperConfig::from_name(model).unwrap(), ..SimConfig::default() };
        let text = toml::to_string(&cfg).unwrap();
        let back: SimConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, cfg, "{text}");
    }
    let cfg: SimConfig = toml::from_str("").unwrap();
    assert_eq!(cfg, SimConfig::default());
}

#[test]
fn toml_errors_name_the_field() {
    let cases = [
        ("[damper]\nmodel = \"magic\"\n", "model"),
        ("[damper]\nc0 = 40.0\n", "model"),
        ("bogus_field = 1\n", "bogus_field"),
        ("[damper]\nmodel = \"mr\"\nc9 = 1.0\n", "c9"),
        ("[damper]\nmodel = \"ideal\"\nzeta = 0.3\n", "zeta"),
        ("[plant]\nmass = 3.0\n", "mass"),
        ("[plant]\npreset = \"tank\"\n", "plant.preset"),
        ("[excitation]\nkind = \"chirp\"\n", "kind"),
        ("[excitation]\nkind = \"sine\"\namplitude_m = 0.001\nfreq_hz = 5.0\nphase = 1.0\n", "phase"),
        ("[sensors.daq]\nbitz = 12\n", "bitz"),
    ];
    for (text, field) in cases {
        let e = toml::from_str::<SimConfig>(text).expect_err(text).to_string();
        assert!(e.contains(field), "'{e}' should name {field}");
    }
}
