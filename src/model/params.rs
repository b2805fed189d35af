//! Named model parameters with defaults: parsing `key=value`, rejecting unknown keys and
//! non-finite or out-of-range values with a message that says what to change.

use crate::error::{PbmError, Result};

/// The kind of value a parameter takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamKind {
    /// A finite real number, optionally bounded below (`min`, inclusive unless `strict`).
    Real { min: Option<f64>, strict: bool },
    /// A whole number at least `min`.
    Count { min: usize },
    /// One of a fixed set of words.
    Choice(&'static [&'static str]),
}

/// The declaration of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub default: &'static str,
    pub kind: ParamKind,
    pub help: &'static str,
}

impl ParamSpec {
    /// A real parameter with no bound.
    pub const fn real(name: &'static str, default: &'static str, help: &'static str) -> ParamSpec {
        ParamSpec { name, default, kind: ParamKind::Real { min: None, strict: false }, help }
    }
    /// A real parameter that must be `> 0`.
    pub const fn positive(name: &'static str, default: &'static str, help: &'static str) -> ParamSpec {
        ParamSpec { name, default, kind: ParamKind::Real { min: Some(0.0), strict: true }, help }
    }
    /// A real parameter that must be `≥ 0`.
    pub const fn nonneg(name: &'static str, default: &'static str, help: &'static str) -> ParamSpec {
        ParamSpec { name, default, kind: ParamKind::Real { min: Some(0.0), strict: false }, help }
    }
    /// A whole-number parameter `≥ min`.
    pub const fn count(name: &'static str, default: &'static str, min: usize, help: &'static str) -> ParamSpec {
        ParamSpec { name, default, kind: ParamKind::Count { min }, help }
    }
    /// A parameter that takes one of `options`.
    pub const fn choice(
        name: &'static str,
        default: &'static str,
        options: &'static [&'static str],
        help: &'static str,
    ) -> ParamSpec {
        ParamSpec { name, default, kind: ParamKind::Choice(options), help }
    }
}

impl ParamSpec {
    /// The kind's name for catalogues: `real`, `count` or `choice`.
    pub fn type_name(&self) -> &'static str {
        match self.kind {
            ParamKind::Real { .. } => "real",
            ParamKind::Count { .. } => "count",
            ParamKind::Choice(_) => "choice",
        }
    }

    /// The lower bound, if any, and whether it is excluded.
    pub fn min(&self) -> Option<(f64, bool)> {
        match self.kind {
            ParamKind::Real { min, strict } => min.map(|m| (m, strict)),
            ParamKind::Count { min } => Some((min as f64, false)),
            ParamKind::Choice(_) => None,
        }
    }

    /// The words a choice parameter takes.
    pub fn choices(&self) -> Option<&'static [&'static str]> {
        match self.kind {
            ParamKind::Choice(c) => Some(c),
            _ => None,
        }
    }

    /// The unit, read from the help text's last parenthesis when it is one (`(N/m)`, `(kg)`,
    /// `(s)`, `(1/s)`): short, no spaces, and for a real parameter. `None` for dimensionless or
    /// undocumented ones.
    pub fn unit(&self) -> Option<&'static str> {
        if !matches!(self.kind, ParamKind::Real { .. }) {
            return None;
        }
        let h = self.help.trim_end();
        let open = h.rfind('(')?;
        let close = h[open..].find(')')? + open;
        let u = &h[open + 1..close];
        let unitish =
            !u.is_empty() && u.chars().count() <= 12 && !u.contains(' ') && !u.contains('=') && !u.contains(',');
        unitish.then_some(u)
    }

    /// The range as text: `> 0`, `≥ 0`, `≥ 2`, `a|b|c`, or `any`.
    pub fn range_text(&self) -> String {
        match (self.choices(), self.min()) {
            (Some(c), _) => c.join("|"),
            (None, Some((m, true))) => format!("> {m}"),
            (None, Some((m, false))) => format!("≥ {m}"),
            (None, None) => "any".into(),
        }
    }
}

/// Parameters renamed so that one word has one meaning across models: `(model, old, new)`.
/// `damping` is always a rate (1/s) and `damping_time` a stiffness-proportional damping time (s);
/// `mu` (or `mu_<contact>`) a friction coefficient, `friction_eps` its regularisation speed (m/s);
/// `k_<obstacle>` a per-node contact penalty (N/m); `radius` a strand's cross-section. An old name
/// is refused with one line naming the new one.
pub const RENAMED: &[(&str, &str, &str)] = &[
    ("cloth", "damping", "damping_time"),
    ("cloth", "radius", "sphere_radius"),
    ("cube", "k_contact", "k_ground"),
    ("strand", "internal_damping", "damping_time"),
    ("head", "epsilon", "friction_eps"),
];

/// The new name of `model`'s renamed parameter `key`, if it is one ([`RENAMED`]).
pub fn renamed(model: &str, key: &str) -> Option<&'static str> {
    RENAMED.iter().find(|(m, old, _)| *m == model && *old == key).map(|(_, _, new)| *new)
}

/// Resolved parameter values of one model (defaults overridden by the user's `key=value`s).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    model: String,
    values: Vec<(&'static str, String)>,
}

/// Split `key=value` strings (as given to `--param`).
pub fn parse_assignments(given: &[String]) -> Result<Vec<(String, String)>> {
    let pairs: Vec<(String, String)> = given
        .iter()
        .map(|g| match g.split_once('=') {
            Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
                Ok((k.trim().to_string(), v.trim().to_string()))
            }
            _ => Err(PbmError::MalformedParameter { given: g.clone() }),
        })
        .collect::<Result<_>>()?;
    // a user's repeated key is refused (library callers layer overrides: there the last wins)
    for (n, (k, _)) in pairs.iter().enumerate() {
        if pairs[..n].iter().any(|(j, _)| j == k) {
            return Err(PbmError::InvalidSetting {
                what: "--param",
                requirement: "given once per key (a repeated key would silently keep the last)",
                value: k.clone(),
            });
        }
    }
    Ok(pairs)
}

impl Params {
    /// Validate `overrides` against `specs` and fill in defaults.
    pub fn resolve(model: &str, specs: &[ParamSpec], overrides: &[(String, String)]) -> Result<Params> {
        let mut values: Vec<(&'static str, String)> = specs.iter().map(|s| (s.name, s.default.to_string())).collect();
        for (k, v) in overrides {
            let Some(i) = specs.iter().position(|s| s.name == k) else {
                if let Some(now) = renamed(model, k) {
                    return Err(PbmError::RenamedParameter { model: model.to_string(), key: k.clone(), now });
                }
                return Err(PbmError::UnknownParameter {
                    model: model.to_string(),
                    key: k.clone(),
                    known: specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", "),
                });
            };
            values[i].1 = v.clone();
        }
        for (spec, (_, v)) in specs.iter().zip(&values) {
            let bad = |reason: String| PbmError::InvalidParameter {
                model: model.to_string(),
                key: spec.name.to_string(),
                value: v.clone(),
                reason,
            };
            match spec.kind {
                ParamKind::Real { min, strict } => {
                    let x: f64 = v.parse().map_err(|_| bad("expected a number".into()))?;
                    if !x.is_finite() {
                        return Err(bad("must be finite".into()));
                    }
                    if let Some(m) = min {
                        if (strict && x <= m) || (!strict && x < m) {
                            let op = if strict { ">" } else { "≥" };
                            return Err(bad(format!("must be {op} {m}")));
                        }
                    }
                }
                ParamKind::Count { min } => {
                    let x: usize = v.parse().map_err(|_| bad("expected a whole number".into()))?;
                    if x < min {
                        return Err(bad(format!("must be at least {min}")));
                    }
                }
                ParamKind::Choice(options) => {
                    if !options.contains(&v.as_str()) {
                        return Err(bad(format!("must be one of {}", options.join("|"))));
                    }
                }
            }
        }
        Ok(Params { model: model.to_string(), values })
    }

    fn raw(&self, name: &str) -> &str {
        self.values
            .iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.as_str())
            .unwrap_or_else(|| panic!("model '{}' reads undeclared parameter '{name}'", self.model))
    }

    /// A real parameter (validated by `resolve`).
    pub fn real(&self, name: &str) -> f64 {
        self.raw(name).parse().expect("validated by resolve")
    }

    /// A whole-number parameter (validated by `resolve`).
    pub fn count(&self, name: &str) -> usize {
        self.raw(name).parse().expect("validated by resolve")
    }

    /// A choice parameter (validated by `resolve`).
    pub fn choice(&self, name: &str) -> &str {
        self.raw(name)
    }

    /// All values, for summaries.
    pub fn pairs(&self) -> Vec<(String, String)> {
        self.values.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPECS: [ParamSpec; 2] =
        [ParamSpec::positive("k", "100", "stiffness"), ParamSpec::count("n", "10", 1, "count")];

    #[test]
    fn defaults_fill_in_and_overrides_apply() {
        let p = Params::resolve("m", &SPECS, &[("k".into(), "5".into())]).unwrap();
        assert_eq!(p.real("k"), 5.0);
        assert_eq!(p.count("n"), 10);
    }

    #[test]
    fn unknown_nonfinite_and_out_of_range_values_are_errors() {
        assert!(matches!(
            Params::resolve("m", &SPECS, &[("q".into(), "1".into())]),
            Err(PbmError::UnknownParameter { .. })
        ));
        for bad in ["inf", "NaN", "-1", "0", "abc"] {
            assert!(Params::resolve("m", &SPECS, &[("k".into(), bad.into())]).is_err(), "{bad}");
        }
        assert!(Params::resolve("m", &SPECS, &[("n".into(), "0".into())]).is_err());
        assert!(parse_assignments(&["k100".into()]).is_err());
    }
}
