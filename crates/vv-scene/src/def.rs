//! The scene file format: plain serde data, exactly what a user writes in RON.
//!
//! Every struct rejects unknown keys so that a misspelt field is an error, not a silent default.
//! Resolution into world-space objects happens in [`crate::Scene::from_def`].

use serde::{Deserialize, Serialize};

/// Fixed-size arrays written as RON lists (`[1.0, 2.0, 3.0]`) rather than tuples, with a
/// length check that names the expected count.
pub(crate) mod seq {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::marker::PhantomData;

    pub fn serialize<S: Serializer, T: Serialize, const N: usize>(
        v: &[T; N],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter())
    }

    pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Copy + Default,
    {
        struct V<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for V<T, N> {
            type Value = [T; N];
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a list of {N} numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<[T; N], A::Error> {
                let mut out = [T::default(); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = a.next_element()?.ok_or_else(|| {
                        A::Error::custom(format!("expected {N} numbers, got {i}"))
                    })?;
                }
                if a.next_element::<T>()?.is_some() {
                    return Err(A::Error::custom(format!("expected {N} numbers, got more")));
                }
                Ok(out)
            }
        }
        d.deserialize_seq(V::<T, N>(PhantomData))
    }
}

/// A whole scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDef {
    pub camera: CameraDef,
    /// Background colour, linear RGB in [0, 1]; what a ray sees once nothing else is left.
    #[serde(with = "seq", default)]
    pub background: [f64; 3],
    #[serde(default)]
    pub lights: Vec<LightDef>,
    #[serde(default)]
    pub textures: Vec<TextureDef>,
    pub objects: Vec<ObjectDef>,
}

fn default_up() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

/// A pinhole camera. World is right-handed, y up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDef {
    #[serde(with = "seq")]
    pub eye: [f64; 3],
    #[serde(with = "seq")]
    pub target: [f64; 3],
    #[serde(with = "seq", default = "default_up")]
    pub up: [f64; 3],
    /// Vertical field of view, degrees, in (0, 180).
    pub fov_deg: f64,
    /// Near and far distances along the view axis (eye depth), world units, 0 < near < far.
    pub near: f64,
    pub far: f64,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
    /// Fit the screen cube's depth axis to where the objects can be (`vv_scene::window`):
    /// near and far move in to the depth window of the objects. Default true.
    #[serde(default = "default_true")]
    pub fit_depth: bool,
}

fn default_true() -> bool {
    true
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum LightDef {
    /// Light arriving from infinitely far along `direction` (the direction the light travels).
    Directional {
        #[serde(with = "seq")]
        direction: [f64; 3],
        #[serde(with = "seq")]
        color: [f64; 3],
    },
    /// A point light at `position` (no fall-off).
    Point {
        #[serde(with = "seq")]
        position: [f64; 3],
        #[serde(with = "seq")]
        color: [f64; 3],
    },
}

/// Translate, rotate (Euler angles in degrees, applied about x, then y, then z), scale.
/// The matrix is `T · Rz · Ry · Rx · S`: scale first, translate last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransformDef {
    #[serde(with = "seq")]
    pub translate: [f64; 3],
    #[serde(with = "seq")]
    pub rotate_deg: [f64; 3],
    #[serde(with = "seq")]
    pub scale: [f64; 3],
}

impl Default for TransformDef {
    fn default() -> Self {
        TransformDef {
            translate: [0.0; 3],
            rotate_deg: [0.0; 3],
            scale: [1.0; 3],
        }
    }
}

/// A base quadric in its local frame. Convention: Q ≥ 0 inside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ShapeDef {
    /// Q = r² − |x|².
    Sphere { radius: f64 },
    /// Q = 1 − (x/a)² − (y/b)² − (z/c)².
    Ellipsoid {
        #[serde(with = "seq")]
        radii: [f64; 3],
    },
    /// Infinite cylinder along local y: Q = r² − x² − z².
    Cylinder { radius: f64 },
    /// Infinite double cone along local y, apex at the origin: Q = tan²(α)·y² − x² − z².
    Cone { half_angle_deg: f64 },
    /// Paraboloid opening towards +y, vertex at the origin: Q = 4·f·y − x² − z².
    Paraboloid { focal_length: f64 },
    /// Half-space below a plane: Q = offset − n·x with n normalised (n points outwards).
    Plane {
        #[serde(with = "seq")]
        normal: [f64; 3],
        offset: f64,
    },
    /// Raw coefficients (a b c d e f g h i j):
    /// Q = a x² + b y² + c z² + d xy + e xz + f yz + g x + h y + i z + j.
    Raw {
        #[serde(with = "seq")]
        coefficients: [f64; 10],
    },
}

/// A perturbation term f·R(Q) with R(t) = max(t, 0)³. Its transform is relative to its object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationDef {
    pub shape: ShapeDef,
    #[serde(default)]
    pub transform: TransformDef,
    /// f: positive bulges the surface out, negative dents it.
    pub amplitude: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectDef {
    pub name: String,
    pub shape: ShapeDef,
    #[serde(default)]
    pub transform: TransformDef,
    #[serde(default)]
    pub perturbations: Vec<PerturbationDef>,
    pub material: MaterialDef,
}

fn d_ambient() -> f64 {
    0.1
}
fn d_diffuse() -> f64 {
    0.8
}
fn d_specular() -> f64 {
    0.3
}
fn d_shininess() -> f64 {
    20.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum MaterialDef {
    /// Phong-lit opaque surface.
    Opaque {
        #[serde(with = "seq")]
        color: [f64; 3],
        #[serde(default = "d_ambient")]
        ambient: f64,
        #[serde(default = "d_diffuse")]
        diffuse: f64,
        #[serde(default = "d_specular")]
        specular: f64,
        #[serde(default = "d_shininess")]
        shininess: f64,
    },
    /// Emissive-absorbing medium: extinction `density` per world unit (P = 1 − e^(−density·ΔZ)),
    /// optionally modulated by a texture whose colour also tints the medium.
    Translucent {
        #[serde(with = "seq")]
        color: [f64; 3],
        density: f64,
        #[serde(default)]
        texture: Option<String>,
        #[serde(default)]
        opacity: OpacityFrom,
    },
}

/// How a texel's colour gives its opacity (paper §4): opac = (R+G+B)/3 or 1 − that.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum OpacityFrom {
    #[default]
    Proportional,
    Inverse,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Parameterization {
    /// Layers perpendicular to texture-space z inside the cube [−1, 1]³; x, y scale to the size.
    #[default]
    Layered,
    /// Longitude, latitude and radius about the texture-space origin.
    Spherical,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Filter {
    /// One texel of the nearest MIP level.
    Nearest,
    /// Four texels of one level (the nearest layer).
    Bilinear,
    /// Bilinear in two adjacent levels, blended by the fractional LOD.
    #[default]
    Trilinear,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TextureSource {
    /// Seeded fractal value noise, tileable, values in [0, 1] on all three channels.
    Noise {
        seed: u64,
        /// Texels along x, y, z (layers); each a power of two.
        #[serde(with = "seq")]
        size: [u32; 3],
        #[serde(default = "d_octaves")]
        octaves: u32,
        /// Lattice cells across the texture for the first octave (a power of two).
        #[serde(default = "d_cells")]
        cells: u32,
    },
    /// One image file per layer, paths relative to the scene file; all the same power-of-two size.
    Images { files: Vec<String> },
}

fn d_octaves() -> u32 {
    3
}
fn d_cells() -> u32 {
    4
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureDef {
    pub name: String,
    #[serde(default)]
    pub transform: TransformDef,
    #[serde(default)]
    pub parameterization: Parameterization,
    pub source: TextureSource,
    #[serde(default)]
    pub filter: Filter,
}
