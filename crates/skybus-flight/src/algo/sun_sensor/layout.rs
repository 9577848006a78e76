//! The detector layout: normals from TOML, the paper's 13, masks of detector sets.

use super::*;

/// Detector aperture normals (stored as unit vectors).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorLayout {
    normals: Vec<[f64; 3]>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LayoutFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
    detector: Vec<DetectorEntry>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DetectorEntry {
    normal: [f64; 3],
}

impl DetectorLayout {
    /// Validate and normalise: each normal finite and non-zero (any length; scaled to unit),
    /// 3 ≤ n ≤ [`MAX_DETECTORS`], the normals spanning 3-D. `origin` names the source in errors.
    pub fn new(normals: Vec<[f64; 3]>, origin: &str) -> Result<Self, SunError> {
        let n = normals.len();
        if n < 3 {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("{n} detectors; at least 3 are needed"),
            });
        }
        if n > MAX_DETECTORS {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("{n} detectors; at most {MAX_DETECTORS} are supported"),
            });
        }
        let mut out = Vec::with_capacity(n);
        for (i, v) in normals.iter().enumerate() {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SunError::Detector {
                    origin: origin.into(),
                    detector: i + 1,
                    problem: format!("normal {v:?} is not finite"),
                });
            }
            let len = dot(v, v).sqrt();
            if len <= 1e-12 {
                return Err(SunError::Detector {
                    origin: origin.into(),
                    detector: i + 1,
                    problem: format!("normal {v:?} is a zero vector"),
                });
            }
            out.push([v[0] / len, v[1] / len, v[2] / len]);
        }
        let layout = DetectorLayout { normals: out };
        if spd_inverse(&layout.gram(all_mask(n))).is_none() {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("the {n} detector normals do not span 3-D (all in one plane)"),
            });
        }
        Ok(layout)
    }

    /// Parse the TOML layout format (see `config/sun-sensor-13.toml`):
    /// optional `name`, `description`, then one `[[detector]]` table per detector with
    /// `normal = [x, y, z]`. Unknown keys are errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SunError> {
        let file: LayoutFile = toml::from_str(text).map_err(|e| SunError::Parse {
            origin: origin.into(),
            message: e.to_string(),
        })?;
        Self::new(
            file.detector.into_iter().map(|d| d.normal).collect(),
            origin,
        )
    }

    /// Read and parse a layout file.
    pub fn from_file(path: &Path) -> Result<Self, SunError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SunError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// The paper's 13-detector hemisphere (Fig. 3), symmetry axis `y`:
    /// `e_1 = (0, 1, 0)`; `e_i = (½ cos α_i, √3/2, ½ sin α_i)`, `α_i = π/3 (i−2)`, i = 2…7
    /// (30° from the axis); `e_i = (√3/2 cos α_i, ½, √3/2 sin α_i)`, `α_i = π/6 + π/3 (i−8)`,
    /// i = 8…13 (60° from the axis). `E_Σ = diag(3, 7, 3)`.
    pub fn paper_default() -> Self {
        let s3 = 3f64.sqrt() / 2.0;
        let mut n = vec![[0.0, 1.0, 0.0]];
        for i in 2..=7 {
            let a = std::f64::consts::PI / 3.0 * (i as f64 - 2.0);
            n.push([0.5 * a.cos(), s3, 0.5 * a.sin()]);
        }
        for i in 8..=13 {
            let a = std::f64::consts::PI / 6.0 + std::f64::consts::PI / 3.0 * (i as f64 - 8.0);
            n.push([s3 * a.cos(), 0.5, s3 * a.sin()]);
        }
        DetectorLayout::new(n, "paper_default").expect("paper layout is valid")
    }

    /// The layout as TOML in the format [`Self::from_toml_str`] reads.
    pub fn to_toml_string(&self, name: Option<&str>) -> String {
        let f = LayoutFile {
            name: name.map(str::to_string),
            description: None,
            detector: self
                .normals
                .iter()
                .map(|&normal| DetectorEntry { normal })
                .collect(),
        };
        toml::to_string(&f).expect("layout serialises")
    }

    pub fn normals(&self) -> &[[f64; 3]] {
        &self.normals
    }

    pub fn len(&self) -> usize {
        self.normals.len()
    }

    pub fn is_empty(&self) -> bool {
        self.normals.is_empty()
    }

    /// Mask of all detectors.
    pub fn all(&self) -> u64 {
        all_mask(self.len())
    }

    /// `E_Σ = Σ_{i∈mask} e_i e_iᵀ`.
    pub fn gram(&self, mask: u64) -> Matrix3<f64> {
        let mut m = Matrix3::zeros();
        for (i, n) in self.normals.iter().enumerate() {
            if mask >> i & 1 == 1 {
                let e = v3(*n);
                m += e * e.transpose();
            }
        }
        m
    }

    /// Detectors with `e_iᵀ e_c > threshold` (lit, and bright enough to pass the threshold
    /// without noise).
    pub fn illuminated(&self, e_c: [f64; 3], threshold: f64) -> u64 {
        let mut m = 0u64;
        for (i, n) in self.normals.iter().enumerate() {
            if dot(n, &e_c) > threshold {
                m |= 1 << i;
            }
        }
        m
    }
}

pub(super) fn all_mask(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

/// 0-based indices of the set bits.
pub fn mask_to_indices(mask: u64) -> Vec<usize> {
    (0..64).filter(|i| mask >> i & 1 == 1).collect()
}

/// Mask from 0-based indices; error names the offending (1-based) detector.
pub fn indices_to_mask(idx: &[usize], n: usize) -> Result<u64, SunError> {
    let mut m = 0u64;
    for &i in idx {
        if i >= n {
            return Err(SunError::NoSuchDetector {
                detector: i + 1,
                count: n,
            });
        }
        m |= 1 << i;
    }
    Ok(m)
}
