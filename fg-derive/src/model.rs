//! `#[model(...)]` on `impl Model for T`: the model's header from one line (the syntax is on
//! the attribute, `fg_core::model`).

use proc_macro2::{Span, TokenStream as Tokens};
use quote::quote;
use syn::meta::ParseNestedMeta;
use syn::parse::Parser;
use syn::{Expr, ImplItem, ItemImpl, Type};

/// The attribute `#[model(args)]` applied to `item`.
pub fn attribute(args: Tokens, item: Tokens) -> syn::Result<Tokens> {
    let mut parsed = Args::default();
    syn::meta::parser(|m| parsed.parse(m)).parse2(args)?;
    expand(parsed, syn::parse2(item)?)
}

#[derive(Default)]
struct Args {
    vars: Option<Type>,
    residual: Option<Type>,
    config: Option<Type>,
    sigmas: Option<Expr>,
}

impl Args {
    fn parse(&mut self, meta: ParseNestedMeta) -> syn::Result<()> {
        fn once<T: syn::parse::Parse>(
            slot: &mut Option<T>,
            m: &ParseNestedMeta,
        ) -> syn::Result<()> {
            if slot.is_some() {
                return Err(m.error("given twice"));
            }
            *slot = Some(m.value()?.parse()?);
            Ok(())
        }
        if meta.path.is_ident("vars") {
            once(&mut self.vars, &meta)
        } else if meta.path.is_ident("residual") {
            once(&mut self.residual, &meta)
        } else if meta.path.is_ident("config") {
            once(&mut self.config, &meta)
        } else if meta.path.is_ident("sigmas") {
            once(&mut self.sigmas, &meta)
        } else {
            Err(meta.error("expected `vars`, `residual`, `config` or `sigmas`"))
        }
    }
}

/// `sigmas` without the groups a `macro_rules!` argument or parentheses put around it.
fn bare(sigmas: &Expr) -> &Expr {
    match sigmas {
        Expr::Group(g) => bare(&g.expr),
        Expr::Paren(p) => bare(&p.expr),
        e => e,
    }
}

/// The number of entries of an array literal (`[a, b]` or `[a; n]`), as a const expression.
fn length(sigmas: &Expr) -> Option<Tokens> {
    match bare(sigmas) {
        Expr::Array(a) => {
            let n = a.elems.len();
            Some(quote!(#n))
        }
        Expr::Repeat(r) => {
            let n = &r.len;
            Some(quote!({ #n }))
        }
        _ => None,
    }
}

/// The impl's doc comment as one line (`None` without one); a doc attribute that is not
/// literal text (`include_str!`) is an error.
fn description(item: &ItemImpl) -> syn::Result<Option<String>> {
    let mut lines = Vec::new();
    for a in item.attrs.iter().filter(|a| a.path().is_ident("doc")) {
        match &a.meta {
            syn::Meta::NameValue(syn::MetaNameValue {
                value:
                    Expr::Lit(syn::ExprLit {
                        lit: syn::Lit::Str(s),
                        ..
                    }),
                ..
            }) => lines.push(s.value().trim().to_string()),
            _ => {
                return Err(syn::Error::new_spanned(
                    a,
                    "#[model]: the doc comment is the DESCRIPTION and must be literal text",
                ))
            }
        }
    }
    lines.retain(|l| !l.is_empty());
    Ok((!lines.is_empty()).then(|| lines.join(" ")))
}

fn error(message: &str) -> syn::Error {
    syn::Error::new(Span::call_site(), format!("#[model]: {message}"))
}

fn expand(args: Args, mut item: ItemImpl) -> syn::Result<Tokens> {
    let is_model = item
        .trait_
        .as_ref()
        .and_then(|(_, p, _)| p.segments.last())
        .is_some_and(|s| s.ident == "Model");
    if !is_model {
        return Err(error("goes on an `impl Model for T` block"));
    }
    let written = |name: &str| {
        item.items.iter().any(|i| match i {
            ImplItem::Type(t) => t.ident == name,
            ImplItem::Const(c) => c.ident == name,
            _ => false,
        })
    };
    let mut generated: Vec<Tokens> = Vec::new();
    let mut header = |name: &str, given: Option<Tokens>, default: Option<Tokens>| {
        if written(name) {
            return match given {
                Some(_) => Err(error(&format!(
                    "{name} is both given and written in the impl"
                ))),
                None => Ok(()),
            };
        }
        let t = given
            .or(default)
            .ok_or_else(|| error(&format!("{name} is neither given nor written in the impl")))?;
        generated.push(t);
        Ok(())
    };
    let n = args.sigmas.as_ref().and_then(length);
    if matches!(args.sigmas.as_ref().map(bare), Some(Expr::Array(a)) if a.elems.is_empty()) {
        return Err(error("sigmas: at least one (one per residual component)"));
    }
    if args.sigmas.is_some() && n.is_none() && args.residual.is_none() {
        return Err(error(
            "sigmas is not an array `[a, b]` or `[a; n]`: give `residual = R` too",
        ));
    }
    let given_residual = args.residual.as_ref().map(|r| quote!(type Residual = #r;));
    let sized = n
        .as_ref()
        .map(|n| quote!(type Residual = ::fg_core::nalgebra::SVector<f64, #n>;));
    let sigmas = args.sigmas.as_ref().map(|s| match n {
        Some(_) => quote!(const SIGMAS: &'static [f64] = &#s;),
        None => quote!(const SIGMAS: &'static [f64] = #s;),
    });
    let vars = args.vars.as_ref().map(|v| quote!(type Vars = #v;));
    let config = args.config.as_ref().map(|c| quote!(type Config = #c;));
    let no_config = quote!(
        type Config = ::fg_core::NoConfig;
    );
    header("Vars", vars, None)?;
    header("SIGMAS", sigmas, None)?;
    header("Residual", given_residual, sized)?;
    header("Config", config, Some(no_config))?;
    if !written("DESCRIPTION") {
        let d = description(&item)?.ok_or_else(|| {
            error("the impl's doc comment is the DESCRIPTION: write one (or a `const DESCRIPTION`)")
        })?;
        generated.push(quote!(const DESCRIPTION: &'static str = #d;));
    }
    let parsed: Vec<ImplItem> = generated
        .into_iter()
        .map(syn::parse2)
        .collect::<syn::Result<_>>()?;
    item.items.splice(0..0, parsed);
    Ok(quote!(#item))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(args: Tokens, item: Tokens) -> Result<String, String> {
        attribute(args, item)
            .map(|t| t.to_string())
            .map_err(|e| e.to_string())
    }

    #[test]
    fn the_header_follows_from_the_attribute_and_the_doc_comment() {
        let out = run(
            quote!(vars = (Pose2, Point2), sigmas = [0.1, 0.01]),
            quote! {
                /// Range and bearing:
                /// `[d - z; b - z]`
                impl Model for M { fn f() {} }
            },
        )
        .unwrap();
        for part in [
            "type Vars = (Pose2 , Point2) ;",
            "SVector < f64 , 2usize >",
            "type Config = :: fg_core :: NoConfig ;",
            "const SIGMAS : & 'static [f64] = & [0.1 , 0.01] ;",
            "\"Range and bearing: `[d - z; b - z]`\"",
            "fn f ()",
        ] {
            assert!(out.contains(part), "{part} not in {out}");
        }
        let repeated = run(
            quote!(vars = (Pose3,), config = C, sigmas = [S; 4]),
            quote!(
                #[doc = "d"]
                impl fg_core::Model for M {}
            ),
        )
        .unwrap();
        assert!(
            repeated.contains("SVector < f64 , { 4 } >") && repeated.contains("type Config = C")
        );
        // As a `macro_rules!` passes it: inside an invisible group.
        let grouped = proc_macro2::Group::new(proc_macro2::Delimiter::None, quote!([1.0, 2.0]));
        let from_macro = run(
            quote!(vars = (A,), sigmas = #grouped),
            quote!(
                #[doc = "d"]
                impl Model for M {}
            ),
        )
        .unwrap();
        assert!(
            from_macro.contains("SVector < f64 , 2usize >"),
            "{from_macro}"
        );
    }

    #[test]
    fn what_the_impl_writes_is_kept_and_may_not_be_given_twice() {
        let out = run(
            quote!(vars = (Pose3,), residual = P::Tangent, sigmas = P::SIGMAS),
            quote!(impl Model for M { const DESCRIPTION: &'static str = F::D; }),
        )
        .unwrap();
        assert!(out.contains("type Residual = P :: Tangent") && out.contains("= P :: SIGMAS ;"));
        assert_eq!(out.matches("DESCRIPTION").count(), 1, "{out}");
        let own = run(
            quote!(vars = (Pose3,), sigmas = [1.0]),
            quote!(
                #[doc = "d"]
                impl Model for M {
                    type Residual = R;
                }
            ),
        )
        .unwrap();
        assert_eq!(own.matches("type Residual").count(), 1, "{own}");
        let twice = run(
            quote!(vars = (Pose3,), config = C, sigmas = [1.0]),
            quote!(
                #[doc = "d"]
                impl Model for M {
                    type Config = C;
                }
            ),
        );
        assert!(twice
            .unwrap_err()
            .contains("Config is both given and written"));
    }

    #[test]
    fn a_missing_part_is_an_error_naming_it() {
        let cases = [
            (
                quote!(vars = (A,), sigmas = [1.0]),
                quote!(impl Model for M {}),
                "doc comment",
            ),
            (
                quote!(vars = (A,), sigmas = P::S),
                quote!(
                    #[doc = "d"]
                    impl Model for M {}
                ),
                "give `residual = R` too",
            ),
            (
                quote!(sigmas = [1.0]),
                quote!(
                    #[doc = "d"]
                    impl Model for M {}
                ),
                "Vars is neither",
            ),
            (
                quote!(vars = (A,)),
                quote!(
                    #[doc = "d"]
                    impl Model for M {}
                ),
                "SIGMAS is neither",
            ),
            (
                quote!(vars = (A,), sigmas = [1.0]),
                quote!(impl Other for M {}),
                "impl Model for",
            ),
            (
                quote!(noise = [1.0]),
                quote!(impl Model for M {}),
                "expected `vars`",
            ),
            (
                quote!(vars = (A,), vars = (B,)),
                quote!(impl Model for M {}),
                "given twice",
            ),
            (
                quote!(vars = (A,), sigmas = []),
                quote!(impl Model for M {}),
                "at least one",
            ),
            (
                quote!(vars = (A,), sigmas = [1.0]),
                quote!(
                    #[doc = include_str!("d.txt")]
                    impl Model for M {}
                ),
                "must be literal text",
            ),
        ];
        for (args, item, expected) in cases {
            let e = run(args, item).unwrap_err();
            assert!(e.contains(expected), "{e:?} does not say {expected:?}");
        }
    }
}
