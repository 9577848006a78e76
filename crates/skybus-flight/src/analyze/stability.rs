//! `skybus analyze stability`'s JSON (stability paper): a polynomial's verdict, roots, Hurwitz
//! minors, margin and extreme points, and the closed-form points of an order, from
//! `algo::stability`.

use crate::algo::stability::*;
use serde_json::{json, Value};

/// JSON for `skybus analyze stability --coeffs …`: stability verdict, sorted roots, Hurwitz
/// minors, margin and the extreme points for this polynomial's own three leading
/// coefficients (empty, with `points_error`, when the theorem does not apply).
/// Non-finite numbers serialise as `null`.
pub fn analyze_coeffs_json(coeffs: &[f64]) -> Value {
    let c = trim(coeffs);
    let rts: Vec<Value> = roots(c).iter().map(|&(re, im)| json!([re, im])).collect();
    let mut v = json!({
        "stable": is_stable(c),
        "roots": rts,
        "hurwitz_minors": hurwitz_minors(c),
        "margin": stability_margin(c),
        "points": [],
    });
    if c.len() >= 4 {
        let n = c.len() - 1;
        match extreme_points(n, [c[n - 2], c[n - 1], c[n]]) {
            Ok(p) => v["points"] = json!(p),
            Err(e) => v["points_error"] = json!(e.to_string()),
        }
    } else {
        v["points_error"] = json!(StabilityError::OrderTooSmall {
            order: c.len().saturating_sub(1)
        }
        .to_string());
    }
    v
}

/// JSON for `skybus analyze stability --order N --leading a_{n-2},a_{n-1},a_n`: the closed-form
/// points and whether the recurrent form reproduces them to 1e-9 relative.
pub fn analyze_order_json(order: usize, leading: [f64; 3]) -> Result<Value, StabilityError> {
    let p = extreme_points(order, leading)?;
    let r = extreme_points_recurrent(order, leading)?;
    Ok(json!({
        "order": order,
        "leading": leading,
        "points": p,
        "recurrent_agrees": rel_agree(&p, &r, 1e-9),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_shapes() {
        let v = analyze_coeffs_json(&[6.0, 11.0, 6.0, 1.0]); // (s+1)(s+2)(s+3)
        assert_eq!(v["stable"], true);
        assert_eq!(v["roots"].as_array().unwrap().len(), 3);
        assert_eq!(v["hurwitz_minors"].as_array().unwrap().len(), 3);
        assert!((v["margin"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(v["points"][0]["name"], "max");
        assert!((v["points"][0]["coefficients"][0].as_f64().unwrap() - 66.0).abs() < 1e-12);
        let v = analyze_coeffs_json(&[1.0, 1.0]);
        assert!(v["points_error"].is_string() && v["points"].as_array().unwrap().is_empty());
        let v = analyze_order_json(6, [3.0, 2.0, 1.0]).unwrap();
        assert_eq!(v["order"], 6);
        assert_eq!(v["points"][1]["name"], "B");
        assert_eq!(v["recurrent_agrees"], true);
    }

    #[test]
    fn the_recurrent_form_agrees_in_the_json() {
        for n in 3..=12 {
            let j = analyze_order_json(n, [3.0, 2.0, 1.0]).unwrap();
            assert_eq!(j["recurrent_agrees"], true, "{j}");
        }
    }
}
