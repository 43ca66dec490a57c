//! What a plugin crate declares it registers, and the start-up check that finds what the
//! linker dropped, names registered twice, and fields under names the container reads.

use super::{check_unique, factor_plugin, factor_plugins, FactorPlugin, RegistryError};
/// The registered name of a factor or variable type; `register_model!`, `register_factor!`
/// and `register_variable!` implement it.
pub trait KindName {
    /// `"factor"` or `"variable"`.
    const CATEGORY: &'static str = "factor";
    const KIND: &'static str;
}

/// `a == b`, in a constant.
#[doc(hidden)]
pub const fn same_name(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// What a plugin crate registers, declared once with [`crate::plugin_crate!`]. A binary names
/// the crates it links (`fgrcl_app::main_with(&[&my_crate::PLUGINS])`): naming the declaration
/// links it, and [`check_linked`] finds at start-up whatever the linker dropped.
#[derive(Debug)]
pub struct PluginCrate {
    pub name: &'static str,
    /// The factor kinds the crate registers.
    pub factors: &'static [&'static str],
    /// The variable types the crate registers.
    pub variables: &'static [&'static str],
}

/// Start-up check: every factor kind and variable type the linked crates declare is
/// registered, and no name of either registry is registered twice.
pub fn check_linked(crates: &[&PluginCrate]) -> Result<(), RegistryError> {
    use crate::manifold::{variable_plugin, VariablePlugin};
    for c in crates {
        let factors = c
            .factors
            .iter()
            .map(|&k| ("factor", k, factor_plugin(k).is_ok()));
        let variables = c
            .variables
            .iter()
            .map(|&k| ("variable", k, variable_plugin(k).is_ok()));
        if let Some((category, kind, _)) = factors.chain(variables).find(|e| !e.2) {
            return Err(RegistryError::Missing {
                krate: c.name,
                category,
                kind,
            });
        }
    }
    check_unique::<FactorPlugin>()?;
    check_unique::<VariablePlugin>()?;
    match field_problems().into_iter().next() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Every registered kind or variable type whose fields or name clash with what the container
/// reads itself (the start-up check reports the first).
pub fn field_problems() -> Vec<RegistryError> {
    let factors = factor_plugins().into_iter().flat_map(check_fields);
    let variables = crate::registry::plugins::<crate::manifold::VariablePlugin>()
        .into_iter()
        .filter_map(|v| check_variable(v).err());
    factors.chain(variables).collect()
}

/// A plugin's variable type may not take a built-in type's name, nor save a field under
/// `type` or `key` (the saved entry's own).
fn check_variable(v: &crate::manifold::VariablePlugin) -> Result<(), RegistryError> {
    if crate::values::BUILT_IN.contains(&v.name) {
        return Err(RegistryError::BuiltInName { name: v.name });
    }
    match (v.fields)()
        .iter()
        .find(|f| f.name == "type" || f.name == "key")
    {
        Some(f) => Err(RegistryError::Reserved {
            kind: v.name,
            section: "saved",
            field: f.name,
        }),
        None => Ok(()),
    }
}

/// A kind's own field under a name the container reads (`key(s)`, `noise`, `weight`,
/// `robust`, and `kind` in a saved graph) would never reach the kind.
fn check_fields(p: &FactorPlugin) -> Vec<RegistryError> {
    let mut out = Vec::new();
    for (section, fields) in [
        ("measurement", (p.measurement_fields)()),
        ("config", (p.config_fields)()),
    ] {
        for (i, f) in fields.iter().enumerate() {
            let again = fields[..i].iter().any(|g| g.name == f.name);
            let both_keys = f.name == "keys" && fields.iter().any(|g| g.name == "key");
            let kernel = section == "measurement" && f.name == "robust";
            if again || both_keys || kernel || f.name == "kind" {
                out.push(RegistryError::Reserved {
                    kind: p.name,
                    section,
                    field: f.name,
                });
            }
        }
    }
    out
}

/// Declares what a plugin crate registers, by the types that registered it (the names come
/// from their registrations, not written again):
/// `fg_core::plugin_crate!(pub static PLUGINS = [Compass, Height], variables = [RangeBias]);`
/// (the `variables` list is optional). A type in the wrong list does not compile.
#[macro_export]
macro_rules! plugin_crate {
    ($(#[$m:meta])* $vis:vis static $name:ident = [$($ty:ty),* $(,)?]
        $(, variables = [$($var:ty),* $(,)?])? $(,)?;) => {
        $(#[$m])*
        $vis static $name: $crate::registry::PluginCrate = $crate::registry::PluginCrate {
            name: env!("CARGO_PKG_NAME"),
            factors: &[$(<$ty as $crate::registry::KindName>::KIND),*],
            variables: &[$($(<$var as $crate::registry::KindName>::KIND),*)?],
        };
        $(const _: () = assert!(
            $crate::registry::same_name(<$ty as $crate::registry::KindName>::CATEGORY, "factor"),
            "a variable type in the factor list of plugin_crate!"
        );)*
        $($(const _: () = assert!(
            $crate::registry::same_name(<$var as $crate::registry::KindName>::CATEGORY, "variable"),
            "a factor type in the variables list of plugin_crate!"
        );)*)?
    };
}
