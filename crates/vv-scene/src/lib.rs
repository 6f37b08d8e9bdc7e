//! The scene model of vvsim: what a scene file says (`def`), how it is checked (`validate`),
//! and what it resolves to: a camera with its projective transform, free forms in world space,
//! textures with MIP pyramids, lights, and the material semantics (Phong colour of a surface
//! point, density and colour of a medium) that every renderer shares.
//!
//! Everything here is the *definition* of the picture. How a picture is computed (subdivision,
//! ray marching, accumulation) lives in the renderers, which share none of that code.

pub mod camera;
pub mod def;
pub mod frame;
pub mod input;
pub mod locate;
pub mod quadric;
pub mod texture;
mod validate;
pub mod window;

pub use camera::Camera;
pub use def::*;
pub use frame::Frame;
pub use locate::Seg;
pub use quadric::{FreeForm, Perturbation, Quadric};
pub use texture::Texture;

use glam::DVec3;
use std::path::{Path, PathBuf};

/// Largest accepted image side, pixels.
pub const MAX_RESOLUTION: u32 = 8192;
/// Most objects in one scene (an object mask is a 64-bit word in hardware).
pub const MAX_OBJECTS: usize = 64;
/// Most perturbations on one free form.
pub const MAX_PERTURBATIONS: usize = 16;
/// Most texels along one texture axis.
pub const MAX_TEXTURE_SIDE: u32 = 1024;
/// Most texels in one texture's level 0.
pub const MAX_TEXELS: u64 = 1 << 24;

/// A scene file that cannot be used, with where and why. Displays as one line:
/// `file:line:col: field: message`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: {msg}")]
    Io { file: String, msg: String },
    #[error("{file}:{line}:{col}: {msg}")]
    Parse {
        file: String,
        line: usize,
        col: usize,
        msg: String,
    },
    #[error("{file}:{line}:{col}: field `{field}`: {msg}")]
    Invalid {
        file: String,
        line: usize,
        col: usize,
        field: String,
        msg: String,
    },
}

/// A validation failure before it is located in the source text.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub path: Vec<Seg>,
    pub msg: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Light {
    /// Unit vector from the surface towards the light.
    Directional {
        to_light: DVec3,
        color: DVec3,
    },
    Point {
        position: DVec3,
        color: DVec3,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub enum Material {
    Opaque {
        color: DVec3,
        ambient: f64,
        diffuse: f64,
        specular: f64,
        shininess: f64,
    },
    Translucent {
        color: DVec3,
        density: f64,
        texture: Option<usize>,
        opacity: OpacityFrom,
    },
}

impl Material {
    pub fn is_opaque(&self) -> bool {
        matches!(self, Material::Opaque { .. })
    }

    /// Extinction per world unit and colour of this medium given its texel colour (None when
    /// untextured): σ = density · opac(texel), colour = material colour ∘ texel colour, with
    /// opac = (R+G+B)/3 or 1 − that (paper §4). Opaque materials have no medium.
    pub fn medium_of_texel(&self, texel: Option<[f64; 3]>) -> (f64, DVec3) {
        let Material::Translucent {
            color,
            density,
            opacity,
            ..
        } = *self
        else {
            return (0.0, DVec3::ZERO);
        };
        match texel {
            None => (density, color),
            Some(t) => {
                let mean = (t[0] + t[1] + t[2]) / 3.0;
                let opac = match opacity {
                    OpacityFrom::Proportional => mean,
                    OpacityFrom::Inverse => 1.0 - mean,
                };
                (density * opac, color * DVec3::from(t))
            }
        }
    }
}

/// A free form with its material, in world space.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: String,
    pub form: FreeForm,
    pub material: Material,
}

/// A resolved, validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub def: SceneDef,
    pub camera: Camera,
    pub background: DVec3,
    pub lights: Vec<Light>,
    pub objects: Vec<Object>,
    pub textures: Vec<Texture>,
}

impl SceneDef {
    /// Level-0 sizes (x, y, layers) of the textures an object uses, known without building
    /// them: a noise texture's `size`, image layers by their headers (an unreadable header
    /// counts as the largest side allowed). For estimating memory before anything is built.
    pub fn used_texture_dims(&self, base: &Path) -> Vec<[usize; 3]> {
        self.textures
            .iter()
            .filter(|t| {
                self.objects.iter().any(|o| {
                    matches!(&o.material, MaterialDef::Translucent { texture: Some(n), .. } if n == &t.name)
                })
            })
            .map(|t| match &t.source {
                TextureSource::Noise { size, .. } => size.map(|n| n as usize),
                TextureSource::Images { files } => {
                    let side = MAX_TEXTURE_SIDE as usize;
                    let (w, h) = files
                        .first()
                        .and_then(|f| image::image_dimensions(resolve_path(base, f)).ok())
                        .map_or((side, side), |(w, h)| {
                            ((w as usize).min(side), (h as usize).min(side))
                        });
                    [w, h, files.len()]
                }
            })
            .collect()
    }
}

impl Scene {
    /// The image files the scene's textures read (resolved against `base`, the scene file's
    /// folder): inputs no output may overwrite.
    pub fn layer_files(&self, base: &Path) -> Vec<PathBuf> {
        self.def
            .textures
            .iter()
            .flat_map(|t| match &t.source {
                def::TextureSource::Images { files } => {
                    files.iter().map(|f| resolve_path(base, f)).collect()
                }
                _ => Vec::new(),
            })
            .collect()
    }

    /// Reads, parses, validates and resolves a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let src = input::read_text(path)?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::parse(&src, &file, &base, None)
    }

    /// Parses scene text. `file` names it in errors; image paths are relative to `base`.
    /// `size` overrides the camera's width and height.
    pub fn parse(
        src: &str,
        file: &str,
        base: &Path,
        size: Option<(u32, u32)>,
    ) -> Result<Scene, SceneError> {
        let mut def = parse_def(src, file)?;
        if let Some((w, h)) = size {
            def.camera.width = w;
            def.camera.height = h;
        }
        Scene::from_def(def, base).map_err(|e| locate_error(src, file, e))
    }

    /// Validates and resolves a parsed scene. Textures no object uses are not built
    /// ([`Texture::unbuilt`]).
    pub fn from_def(def: SceneDef, base: &Path) -> Result<Scene, Invalid> {
        validate::validate(&def)?;
        validate::resolve(def, base, validate::Build::Used)
    }

    /// Checks scene text as [`Scene::parse`] does, without building any texture (`vvsim
    /// check`): every rule is applied, image layers are read, no pyramid is made.
    pub fn check(src: &str, file: &str, base: &Path) -> Result<(), SceneError> {
        let def = parse_def(src, file)?;
        validate::validate(&def)
            .and_then(|()| validate::resolve(def, base, validate::Build::Nothing))
            .map(|_| ())
            .map_err(|e| locate_error(src, file, e))
    }

    /// Phong colour of an opaque surface point with outward unit normal `n` seen from `eye`.
    /// Two-sided: a normal facing away from the viewer is flipped. Shadows are not modelled.
    pub fn shade(&self, material: &Material, x: DVec3, n: DVec3) -> DVec3 {
        let Material::Opaque {
            color,
            ambient,
            diffuse,
            specular,
            shininess,
        } = *material
        else {
            return DVec3::ZERO;
        };
        let v = (self.camera.eye - x).normalize_or_zero();
        let n = if n.dot(v) < 0.0 { -n } else { n };
        let mut c = color * ambient;
        for light in &self.lights {
            let (l, lc) = match *light {
                Light::Directional { to_light, color } => (to_light, color),
                Light::Point { position, color } => ((position - x).normalize_or_zero(), color),
            };
            let ndl = n.dot(l);
            if ndl <= 0.0 {
                continue;
            }
            c += color * lc * (diffuse * ndl);
            let r = 2.0 * ndl * n - l;
            // Clamped: rounding can put r·v a hair above 1, and 1.0000000000000002^shininess
            // is infinite for a large (legal) shininess.
            let rv = r.dot(v).clamp(0.0, 1.0);
            if specular > 0.0 && rv > 0.0 {
                c += lc * (specular * rv.powf(shininess));
            }
        }
        c
    }

    /// Extinction per world unit and colour of a translucent object's medium at `x`, with the
    /// texture (if any) read at level of detail `lod` (see [`Material::medium_of_texel`]).
    pub fn medium(&self, material: &Material, x: DVec3, lod: f64) -> (f64, DVec3) {
        let texel = match *material {
            Material::Translucent {
                texture: Some(t), ..
            } => Some(self.textures[t].sample(x, lod)),
            _ => None,
        };
        material.medium_of_texel(texel)
    }

    /// The level of detail at which `material`'s texture covers `extent` world units.
    pub fn lod(&self, material: &Material, extent: f64, bias: f64) -> f64 {
        match *material {
            Material::Translucent {
                texture: Some(t), ..
            } => self.textures[t].lod(extent, bias),
            _ => 0.0,
        }
    }

    /// Finest level-0 texel size among the textures bound to translucent objects, if any.
    pub fn finest_texel(&self) -> Option<f64> {
        self.objects
            .iter()
            .filter_map(|o| match o.material {
                Material::Translucent {
                    texture: Some(t), ..
                } => Some(self.textures[t].texel_world),
                _ => None,
            })
            .min_by(f64::total_cmp)
    }
}

/// Parses RON text into a [`SceneDef`], with RON's own position for syntax and type errors.
pub fn parse_def(src: &str, file: &str) -> Result<SceneDef, SceneError> {
    parse_ron(src, file)
}

/// Parses RON text into any config type, with RON's position for syntax and type errors,
/// the field being read there (`field `camera.width``) and a message in our words; an
/// unknown field is pointed at where it is written. Shared by the scene and arch loaders.
/// A leading byte-order mark is ignored; excerpts of the text are cut short.
pub fn parse_ron<T: serde::de::DeserializeOwned>(src: &str, file: &str) -> Result<T, SceneError> {
    let src = input::strip_bom(src).unwrap_or(src);
    ron::Options::default().from_str::<T>(src).map_err(|e| {
        let (mut line, mut col) = (e.position.line, e.position.col);
        // RON reports an unknown field where it noticed it (often the next key); point at
        // the field itself: its last occurrence as a key before that position.
        if let ron::Error::NoSuchStructField { found, .. } = &e.code {
            if let Some(pos) = last_key_before(src, found, line, col) {
                (line, col) = pos;
            }
        }
        let mut path = locate::path_at(src, line, col);
        let msg = parse_message(&e.code, src, line, col, &mut path);
        if path.is_empty() {
            SceneError::Parse {
                file: file.to_string(),
                line,
                col,
                msg,
            }
        } else {
            SceneError::Invalid {
                file: file.to_string(),
                line,
                col,
                field: input::truncate(&locate::path_string(&path)),
                msg,
            }
        }
    })
}

/// A RON error in our words (names quoted, excerpts truncated); `path` is the field being
/// read, adjusted where the error concerns a field name rather than a value.
fn parse_message(
    code: &ron::Error,
    src: &str,
    line: usize,
    col: usize,
    path: &mut Vec<Seg>,
) -> String {
    use ron::Error as E;
    let t = input::truncate;
    let list = |names: &[&str]| {
        names
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    // The character RON stopped at, and whether a number's digits come just before it.
    let at: Vec<char> = src
        .lines()
        .nth(line.saturating_sub(1))
        .unwrap_or("")
        .chars()
        .collect();
    let here = at.get(col.saturating_sub(1)).copied();
    let after_digit = col >= 2 && at.get(col - 2).is_some_and(|c| c.is_ascii_digit());
    match code {
        E::NoSuchStructField {
            expected, found, ..
        } => {
            path.push(Seg::Field(found.clone()));
            format!(
                "unknown field `{}`; expected one of {}",
                t(found),
                list(expected)
            )
        }
        E::MissingStructField { field, .. } => {
            // The error is at the struct's end: a key being read there (no comma after the
            // last field) is not the missing one.
            let upto: String = src
                .lines()
                .take(line)
                .enumerate()
                .map(|(i, l)| {
                    if i + 1 == line {
                        l.chars().take(col.saturating_sub(1)).collect::<String>()
                    } else {
                        format!("{l}\n")
                    }
                })
                .collect();
            let prev = upto
                .trim_end_matches(|c: char| c.is_whitespace() || c == ')')
                .chars()
                .last();
            if !matches!(prev, Some(',' | '(')) && matches!(path.last(), Some(Seg::Field(_))) {
                path.pop();
            }
            path.push(Seg::Field(field.to_string()));
            format!("missing field `{field}`")
        }
        E::DuplicateStructField { field, .. } => {
            if path.last() != Some(&Seg::Field(field.to_string())) {
                path.push(Seg::Field(field.to_string()));
            }
            format!("field `{field}` is given twice")
        }
        E::NoSuchEnumVariant {
            expected, found, ..
        } => format!(
            "unknown variant `{}`; expected one of {}",
            t(found),
            list(expected)
        ),
        E::ExpectedComma if after_digit && matches!(here, Some('.' | 'e' | 'E')) => {
            "expected an integer, found a number with a fraction or an exponent".into()
        }
        E::ExpectedInteger => "expected an integer".into(),
        E::ExpectedFloat => "expected a number".into(),
        E::IntegerOutOfBounds => {
            "integer out of range for this field (see the format's documented bounds)".into()
        }
        E::ExpectedComma => "expected a comma or a closing bracket".into(),
        E::Eof => "unexpected end of file (an unclosed bracket?)".into(),
        E::TrailingCharacters => "unexpected text after the end of the file's value".into(),
        E::ExpectedStructLike | E::ExpectedNamedStructLike(_) if line == 1 && col == 1 => {
            "expected `(` opening the file's value".into()
        }
        E::ExpectedDifferentStructName { found, .. } => {
            format!("expected `(`, found the name `{}`", t(found))
        }
        E::Message(m) => {
            // A list's length error comes at its end: the field is the list, not an element.
            if m.starts_with("expected ") && matches!(path.last(), Some(Seg::Index(_))) {
                path.pop();
            }
            t(m)
        }
        other => t(&other.to_string()),
    }
}

/// Line and column of the last `key:` before (line, col), outside comments and strings.
fn last_key_before(src: &str, key: &str, line: usize, col: usize) -> Option<(usize, usize)> {
    if key.is_empty() {
        return None; // `find("")` matches everywhere: the scan below would never advance.
    }
    let mut best = None;
    for (ln, text) in src.lines().enumerate().take(line) {
        let code = text.split("//").next().unwrap_or("");
        let mut from = 0;
        while let Some(i) = code[from..].find(key) {
            let at = from + i;
            let before_ok =
                at == 0 || !code[..at].ends_with(|c: char| c.is_alphanumeric() || c == '_');
            let rest = code[at + key.len()..].trim_start();
            let c1 = at + 1;
            if before_ok && rest.starts_with(':') && (ln + 1 < line || c1 <= col) {
                best = Some((ln + 1, c1));
            }
            from = at + key.len();
        }
    }
    best
}

/// Turns a validation failure into an error that names file, line, column and field.
pub fn locate_error(src: &str, file: &str, e: Invalid) -> SceneError {
    let (line, col) = locate::locate(src, &e.path).unwrap_or((1, 1));
    SceneError::Invalid {
        file: file.to_string(),
        line,
        col,
        field: input::truncate(&locate::path_string(&e.path)),
        msg: input::truncate(&e.msg),
    }
}

/// Resolves a texture image path against the scene file's folder.
pub(crate) fn resolve_path(base: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}
