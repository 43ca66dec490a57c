use fg_core::text::{clip, clip_words, strip_bom, ECHO_MAX};

#[test]
fn long_values_are_cut_and_short_ones_kept() {
    assert_eq!(clip("abc"), "abc");
    let exact = "x".repeat(ECHO_MAX);
    assert_eq!(clip(&exact), exact.as_str());
    let long = "é".repeat(3000);
    let c = clip(&long);
    assert!(c.starts_with(&"é".repeat(ECHO_MAX)), "{c}");
    assert!(c.ends_with("… (3000 characters)"), "{c}");
    assert!(c.chars().count() < 100);
}

#[test]
fn a_byte_order_mark_is_stripped_once() {
    assert_eq!(strip_bom("\u{feff}VERTEX"), "VERTEX");
    assert_eq!(strip_bom("VERTEX"), "VERTEX");
}

#[test]
fn json_with_a_key_twice_is_refused_with_its_place() {
    use fg_core::text::parse_json;
    let v = parse_json(r#"{"a": [1, 2.5, {"b": null}], "c": "x"}"#).unwrap();
    assert_eq!(v, serde_json::json!({"a": [1, 2.5, {"b": null}], "c": "x"}));
    let e = parse_json("{\"a\": 1,\n \"b\": {\"c\": 1, \"c\": 2}}").unwrap_err();
    assert!(e.to_string().contains("key `c` appears twice"), "{e}");
    assert_eq!(e.line(), 2);
    assert!(parse_json("[1] 2").is_err());
}

#[test]
fn long_words_of_a_message_are_cut_and_the_rest_kept() {
    let m = format!(
        "x.y: unknown variant `{}`, expected one of\n  `a`",
        "q".repeat(500)
    );
    let c = clip_words(&m);
    // The word is the backquoted value with its comma: 503 characters.
    assert!(c.starts_with("x.y: unknown variant `qqq"), "{c}");
    assert!(
        c.ends_with("… (503 characters) expected one of\n  `a`"),
        "{c}"
    );
    assert_eq!(clip_words("short words stay"), "short words stay");
}
