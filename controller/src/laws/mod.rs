//! The registry of control laws. Adding a law is one file in this folder
//! and one line in [`registry!`] below.

use rrr_common::config::{Config, ConfigError};
use serde::de::DeserializeOwned;

use crate::law::{JointLaw, LawInput, LawOutput, ObserverInfo, Parameter};
use crate::observer::ObserverDesign;

pub mod dsmc;
pub mod dsmc_flex;
pub mod pd;
pub mod pid_notch;

/// Builds [`Law`], one variant per registered law, dispatched by `match`:
/// no heap and no vtable on the 1 kHz path, and `Clone` like the rest of
/// the controller.
macro_rules! registry {
    ($($variant:ident => $ty:ty),+ $(,)?) => {
        /// One of the registered laws, inline: a law's state is fixed-size
        /// and lives in the controller, not on the heap.
        #[derive(Clone, Debug)]
        #[allow(clippy::large_enum_variant)]
        pub enum Law {
            $($variant($ty)),+
        }

        /// Every registered law: name, config section, sliding.
        pub const LAWS: &[Entry] = &[$(Entry {
            name: <$ty as JointLaw>::NAME,
            section: <$ty as JointLaw>::SECTION,
            sliding: <$ty as JointLaw>::SLIDING,
        }),+];

        impl Law {
            fn build(name: &str, cfg: &Config, obs: &ObserverDesign) -> Option<Result<Self, ConfigError>> {
                $(if name == <$ty as JointLaw>::NAME {
                    return Some(<$ty as JointLaw>::new(cfg, obs).map(Law::$variant));
                })+
                None
            }

            pub fn name(&self) -> &'static str {
                match self { $(Law::$variant(_) => <$ty as JointLaw>::NAME),+ }
            }

            pub fn sliding(&self) -> bool {
                match self { $(Law::$variant(_) => <$ty as JointLaw>::SLIDING),+ }
            }

            #[inline]
            pub fn step(&mut self, x: &LawInput) -> LawOutput {
                match self { $(Law::$variant(l) => l.step(x)),+ }
            }

            #[inline]
            pub fn predict(&mut self, u_star: &[f64; 3]) {
                match self { $(Law::$variant(l) => l.predict(u_star)),+ }
            }

            #[inline]
            pub fn coast(&mut self, last_u_star: &[f64; 3]) {
                match self { $(Law::$variant(l) => l.coast(last_u_star)),+ }
            }

            pub fn reset(&mut self) {
                match self { $(Law::$variant(l) => l.reset()),+ }
            }

            pub fn parameters(&self) -> Vec<Parameter> {
                match self { $(Law::$variant(l) => l.parameters()),+ }
            }

            pub fn observer(&self) -> Option<ObserverInfo> {
                match self { $(Law::$variant(l) => l.observer()),+ }
            }
        }
    };
}

registry! {
    Dsmc => dsmc::DsmcLaw,
    Pd => pd::PdLaw,
    DsmcFlex => dsmc_flex::DsmcFlexLaw,
    PidNotch => pid_notch::PidNotchLaw,
}

/// A registered law as the config and the supervisor know it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Entry {
    pub name: &'static str,
    pub section: &'static str,
    pub sliding: bool,
}

/// The registered law called `name`.
pub fn entry(name: &str) -> Option<&'static Entry> {
    LAWS.iter().find(|e| e.name == name)
}

/// The law's names, for messages: "dsmc, pd, …".
pub fn names() -> String {
    LAWS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

impl Law {
    /// The law `controller.law` selects, designed on `observer`. Every
    /// other law whose section is present is designed too, so that a broken
    /// section is found whichever law runs.
    pub fn new(cfg: &Config, observer: &ObserverDesign) -> Result<Self, ConfigError> {
        check_sections(cfg)?;
        let selected = &cfg.controller.law;
        let mut chosen = None;
        for e in LAWS {
            let present = e.section == "dsmc"
                || e.section == "pd"
                || cfg.controller.laws.contains_key(e.section);
            if e.name == selected || present {
                if let Some(law) = Self::build(e.name, cfg, observer) {
                    let law = law?;
                    if e.name == selected {
                        chosen = Some(law);
                    }
                }
            }
        }
        chosen.ok_or_else(|| {
            ConfigError::new(
                "controller.law",
                format!("= {selected:?} is no registered law (laws: {})", names()),
            )
        })
    }
}

/// Every key of `controller.laws` is a registered law's section.
fn check_sections(cfg: &Config) -> Result<(), ConfigError> {
    for key in cfg.controller.laws.keys() {
        if !LAWS.iter().any(|e| e.section == key) {
            return Err(ConfigError::new(
                format!("controller.{key}"),
                format!(
                    "is no key of [controller] nor a law's section (sections: {})",
                    LAWS.iter()
                        .map(|e| e.section)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The law's section `[controller.<name>]`, typed: a missing section, a
/// missing or unknown key or a wrong type names the section.
pub fn section<T: DeserializeOwned>(cfg: &Config, name: &str) -> Result<T, ConfigError> {
    let field = format!("controller.{name}");
    let value = cfg
        .controller
        .laws
        .get(name)
        .ok_or_else(|| ConfigError::new(&field, "is missing: the law's parameters"))?;
    value
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| ConfigError::new(&field, e.message().trim().to_string()))
}

/// Every law's config rules and design, as the controller would run it
/// (for the launchers and the supervisor, which take the same config).
pub fn check(cfg: &Config) -> Result<(), ConfigError> {
    let observer = crate::observer_design(cfg).map_err(|e| ConfigError::new("observer", e))?;
    Law::new(cfg, &observer).map(|_| ())
}

/// The README's "Adding a control law" example, word for word: compiled and
/// run by the test below, not registered.
#[cfg(test)]
mod p_only;

#[cfg(test)]
mod tests {
    use super::*;
    use rrr_common::Reference;

    fn with_kappa(cfg: &mut Config, kappa: &str) {
        let table: toml::Table = toml::from_str(&format!("kappa = {kappa}")).unwrap();
        cfg.controller
            .laws
            .insert("p_only".into(), toml::Value::Table(table));
    }

    #[test]
    fn the_readmes_example_law_is_this_file_and_does_what_it_says() {
        let readme = include_str!("../../../README.md");
        let file = include_str!("p_only.rs");
        assert!(
            readme.contains(&format!("```rust\n{file}```")),
            "README.md's example law and controller/src/laws/p_only.rs differ"
        );
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml");
        let mut cfg = Config::load(std::path::Path::new(path)).unwrap();
        let design = ObserverDesign::new(2, cfg.timing.ts, 1e4, 1e-11).unwrap();
        with_kappa(&mut cfg, "[400.0, 400.0, 400.0]");
        let mut law = <p_only::POnly as JointLaw>::new(&cfg, &design).unwrap();
        let x = LawInput {
            k: 0,
            measured: true,
            z: [0.0; 3],
            e_bar: [1e-3, -2e-3, 0.0],
            ed_bar: [0.0; 3],
            v_bar: [0.0; 3],
            r: Reference::from_config(&cfg.reference).at_sample(0, cfg.timing.ts),
            ts: cfg.timing.ts,
        };
        let u = law.step(&x).u_star;
        for (u, want) in u.iter().zip([-0.4, 0.8, 0.0]) {
            assert!((u - want).abs() < 1e-12, "{u} vs {want}");
        }
        with_kappa(&mut cfg, "[400.0, -1.0, 400.0]");
        let e = <p_only::POnly as JointLaw>::new(&cfg, &design).unwrap_err();
        assert_eq!(e.to_string(), "controller.p_only.kappa[1] must be > 0");
    }
}
