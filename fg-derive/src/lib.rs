//! `#[model(...)]`: a measurement model's header (its variables, residual, settings, default
//! noise and description) in one line. `#[derive(Schema)]`: the documented fields of a
//! configuration or a measurement, from its type, for `fgrcl plugins` and the registries.
//!
//! Each named field becomes a `fg_core::FieldDoc`: its serde name (`#[serde(rename)]`), its
//! type as written (or `#[schema(ty = "...")]`), its doc comment, and its default as JSON,
//! computed from the value serde would use: the container's `Default` under
//! `#[serde(default)]`, the field type's `Default` under a field's `#[serde(default)]`, the
//! function of `#[serde(default = "f")]`, `null` for an `Option` without one, else
//! `"required"`. `#[serde(flatten)]` splices the inner type's fields; `#[serde(skip)]` and
//! `#[schema(skip)]` leave a field out.

mod model;

use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::quote;
use syn::{parse_macro_input, Attribute, Data, DeriveInput, Fields, LitStr, Type};

#[proc_macro_derive(Schema, attributes(schema))]
pub fn derive_schema(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    match expand(&input) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// `#[fg_core::model(vars = (A, B), sigmas = [σ₁, …])]` on `impl Model for T`: the header of a
/// measurement model. `vars` is `type Vars`; `sigmas = [σ₁, …]` (or `[σ; n]`) is `SIGMAS`, and
/// the residual is `SVector<f64, n>` for its `n` entries unless `residual = R` says otherwise
/// (it must where `sigmas` is not an array, e.g. `P::SIGMAS`); `config = C` is `type Config`
/// (default `NoConfig`); the impl's doc comment, as one line, is `DESCRIPTION`. An item the
/// impl writes itself is not generated, and may not be given in the attribute too.
#[proc_macro_attribute]
pub fn model(args: TokenStream, item: TokenStream) -> TokenStream {
    model::attribute(args.into(), item.into())
        .unwrap_or_else(|e| e.to_compile_error())
        .into()
}

#[derive(Default)]
struct FieldAttrs {
    rename: Option<String>,
    default: Option<Option<syn::Path>>,
    flatten: bool,
    skip: bool,
    ty: Option<String>,
}

/// Reads what the schema needs of `#[serde(...)]` and `#[schema(...)]`, skipping the rest.
fn field_attrs(attrs: &[Attribute]) -> syn::Result<FieldAttrs> {
    let mut a = FieldAttrs::default();
    for attr in attrs {
        if attr.path().is_ident("serde") {
            attr.parse_nested_meta(|meta| {
                let p = &meta.path;
                if p.is_ident("rename") && meta.input.peek(syn::Token![=]) {
                    a.rename = Some(meta.value()?.parse::<LitStr>()?.value());
                } else if p.is_ident("default") {
                    a.default = Some(if meta.input.peek(syn::Token![=]) {
                        Some(meta.value()?.parse::<LitStr>()?.parse()?)
                    } else {
                        None
                    });
                } else if p.is_ident("flatten") {
                    a.flatten = true;
                } else if p.is_ident("skip") || p.is_ident("skip_deserializing") {
                    a.skip = true;
                } else {
                    skip_value(&meta)?;
                }
                Ok(())
            })?;
        } else if attr.path().is_ident("schema") {
            attr.parse_nested_meta(|meta| {
                if meta.path.is_ident("skip") {
                    a.skip = true;
                    Ok(())
                } else if meta.path.is_ident("ty") {
                    a.ty = Some(meta.value()?.parse::<LitStr>()?.value());
                    Ok(())
                } else {
                    Err(meta.error("expected `skip` or `ty = \"...\"`"))
                }
            })?;
        }
    }
    Ok(a)
}

fn skip_value(meta: &syn::meta::ParseNestedMeta<'_>) -> syn::Result<()> {
    if meta.input.peek(syn::Token![=]) {
        meta.value()?.parse::<syn::Expr>()?;
    } else if meta.input.peek(syn::token::Paren) {
        meta.parse_nested_meta(|inner| skip_value(&inner))?;
    }
    Ok(())
}

/// Whether the container says `#[serde(default)]`. Container attributes that change the
/// field names or defaults in ways the schema does not follow (`rename_all`, `default = "f"`)
/// are a compile error, not a silently wrong schema.
fn container_default(attrs: &[Attribute]) -> syn::Result<bool> {
    let mut yes = false;
    for attr in attrs.iter().filter(|a| a.path().is_ident("serde")) {
        attr.parse_nested_meta(|meta| {
            let unsupported = meta.path.is_ident("rename_all")
                || meta.path.is_ident("rename_all_fields")
                || (meta.path.is_ident("default") && meta.input.peek(syn::Token![=]));
            if unsupported {
                return Err(meta.error(
                    "#[derive(Schema)] does not follow this container attribute; name the \
                     fields with #[serde(rename)] and give #[serde(default)] with a Default impl",
                ));
            }
            if meta.path.is_ident("default") {
                yes = true;
            } else {
                skip_value(&meta)?;
            }
            Ok(())
        })?;
    }
    Ok(yes)
}

fn doc(attrs: &[Attribute]) -> String {
    let lines: Vec<String> = attrs
        .iter()
        .filter(|a| a.path().is_ident("doc"))
        .filter_map(|a| match &a.meta {
            syn::Meta::NameValue(nv) => match &nv.value {
                syn::Expr::Lit(syn::ExprLit {
                    lit: syn::Lit::Str(s),
                    ..
                }) => Some(s.value().trim().to_string()),
                _ => None,
            },
            _ => None,
        })
        .collect();
    lines.join(" ").trim().to_string()
}

fn is_option(ty: &Type) -> bool {
    matches!(ty, Type::Path(p) if p.path.segments.last().is_some_and(|s| s.ident == "Option"))
}

fn expand(input: &DeriveInput) -> syn::Result<Tokens> {
    let Data::Struct(data) = &input.data else {
        return Err(syn::Error::new_spanned(
            input,
            "Schema is derived for structs",
        ));
    };
    let fields = match &data.fields {
        Fields::Named(f) => f.named.iter().collect::<Vec<_>>(),
        Fields::Unit => Vec::new(),
        Fields::Unnamed(_) => {
            return Err(syn::Error::new_spanned(input, "Schema needs named fields"));
        }
    };
    let whole_default = container_default(&input.attrs)?;
    let mut pushes = Vec::new();
    for f in fields {
        let a = field_attrs(&f.attrs)?;
        let ty = &f.ty;
        if a.skip {
            continue;
        }
        if a.flatten {
            pushes.push(quote! { v.extend(<#ty as ::fg_core::registry::Schema>::fields()); });
            continue;
        }
        let Some(ident) = f.ident.as_ref() else {
            continue;
        };
        // As serde names it: a raw identifier without its `r#`.
        let name = a.rename.unwrap_or_else(|| {
            let n = ident.to_string();
            n.strip_prefix("r#").map(str::to_string).unwrap_or(n)
        });
        let ty_text =
            a.ty.unwrap_or_else(|| quote!(#ty).to_string().replace(' ', ""));
        let text = quote!(::fg_core::registry::json_text);
        let default = match (&a.default, whole_default) {
            (Some(Some(path)), _) => quote! { ::std::borrow::Cow::Owned(#text(&#path())) },
            (Some(None), _) => {
                quote! { ::std::borrow::Cow::Owned(#text(&<#ty as ::std::default::Default>::default())) }
            }
            (None, true) => quote! {
                ::std::borrow::Cow::Owned(#text(&<Self as ::std::default::Default>::default().#ident))
            },
            (None, false) if is_option(ty) => quote! { ::std::borrow::Cow::Borrowed("null") },
            (None, false) => quote! { ::std::borrow::Cow::Borrowed("required") },
        };
        let doc = doc(&f.attrs);
        pushes.push(quote! {
            v.push(::fg_core::FieldDoc { name: #name, ty: #ty_text, default: #default, doc: #doc });
        });
    }
    let name = &input.ident;
    let (impl_g, ty_g, where_c) = input.generics.split_for_impl();
    Ok(quote! {
        impl #impl_g ::fg_core::registry::Schema for #name #ty_g #where_c {
            fn fields() -> ::std::vec::Vec<::fg_core::FieldDoc> {
                #[allow(unused_mut)]
                let mut v = ::std::vec::Vec::new();
                #(#pushes)*
                v
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::container_default;
    use syn::{parse_quote, Attribute};

    #[test]
    fn container_attributes_the_schema_cannot_follow_are_refused() {
        let plain: Vec<Attribute> = vec![parse_quote!(#[serde(deny_unknown_fields)])];
        assert!(!container_default(&plain).unwrap());
        let default: Vec<Attribute> = vec![parse_quote!(#[serde(default, deny_unknown_fields)])];
        assert!(container_default(&default).unwrap());
        for bad in [
            parse_quote!(#[serde(rename_all = "camelCase")]),
            parse_quote!(#[serde(default = "defaults")]),
            parse_quote!(#[serde(deny_unknown_fields, rename_all_fields = "UPPERCASE")]),
        ] {
            let attrs: Vec<Attribute> = vec![bad];
            let e = container_default(&attrs).unwrap_err().to_string();
            assert!(
                e.contains("does not follow this container attribute"),
                "{e}"
            );
        }
    }
}
