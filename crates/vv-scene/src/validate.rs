//! Checks a parsed scene before anything uses it, and resolves it into world space.
//! Every rejection carries the field path so the caller can point at the line.

use crate::def::*;
use crate::quadric::{transform_matrix, FreeForm, Perturbation, Quadric};
use crate::texture::{noise_level, Level, Texture};
use crate::{
    Camera, Invalid, Light, Material, Object, Scene, Seg, MAX_OBJECTS, MAX_PERTURBATIONS,
    MAX_RESOLUTION, MAX_TEXELS, MAX_TEXTURE_SIDE,
};
use glam::DVec3;
use std::path::Path;

struct Ctx {
    path: Vec<Seg>,
}

impl Ctx {
    fn at<T>(
        &mut self,
        f: &str,
        body: impl FnOnce(&mut Ctx) -> Result<T, Invalid>,
    ) -> Result<T, Invalid> {
        self.path.push(Seg::Field(f.to_string()));
        let r = body(self);
        self.path.pop();
        r
    }
    fn idx<T>(
        &mut self,
        i: usize,
        body: impl FnOnce(&mut Ctx) -> Result<T, Invalid>,
    ) -> Result<T, Invalid> {
        self.path.push(Seg::Index(i));
        let r = body(self);
        self.path.pop();
        r
    }
    fn fail_at<T>(&self, f: &str, msg: impl Into<String>) -> Result<T, Invalid> {
        let mut path = self.path.clone();
        path.push(Seg::Field(f.to_string()));
        Err(Invalid {
            path,
            msg: msg.into(),
        })
    }
}

fn finite(c: &Ctx, f: &str, v: &[f64]) -> Result<(), Invalid> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        c.fail_at(f, "must be finite (no NaN or infinity)")
    }
}

fn positive(c: &Ctx, f: &str, v: f64) -> Result<(), Invalid> {
    finite(c, f, &[v])?;
    if v > 0.0 {
        Ok(())
    } else {
        c.fail_at(f, format!("must be > 0, got {v}"))
    }
}

/// Largest accepted colour component, Phong factor or density. Far beyond any meaningful
/// value, and small enough that products of a few of them (colour × light × diffuse, colour ×
/// density summed over 64 media) cannot overflow f64 and turn a pixel into inf or NaN.
const MAX_FACTOR: f64 = 1e30;

fn colour(c: &Ctx, f: &str, v: &[f64; 3]) -> Result<(), Invalid> {
    finite(c, f, v)?;
    if !v.iter().all(|&x| x >= 0.0) {
        c.fail_at(f, "colour components must be ≥ 0")
    } else if !v.iter().all(|&x| x <= MAX_FACTOR) {
        c.fail_at(f, format!("colour components must be ≤ {MAX_FACTOR:e}"))
    } else {
        Ok(())
    }
}

/// ≥ 0 and ≤ [`MAX_FACTOR`].
fn factor(c: &Ctx, f: &str, v: f64) -> Result<(), Invalid> {
    nonneg(c, f, v)?;
    if v <= MAX_FACTOR {
        Ok(())
    } else {
        c.fail_at(f, format!("must be ≤ {MAX_FACTOR:e}, got {v:e}"))
    }
}

/// A direction: non-zero, and with a length f64 can normalise (not over- or underflowing).
fn direction(c: &Ctx, f: &str, v: &[f64; 3]) -> Result<(), Invalid> {
    finite(c, f, v)?;
    if DVec3::from(*v).length() == 0.0 {
        return c.fail_at(f, "must not be the zero vector");
    }
    if DVec3::from(*v).try_normalize().is_none() {
        return c.fail_at(f, "length is too large or too small to normalise in f64");
    }
    Ok(())
}

fn nonneg(c: &Ctx, f: &str, v: f64) -> Result<(), Invalid> {
    finite(c, f, &[v])?;
    if v >= 0.0 {
        Ok(())
    } else {
        c.fail_at(f, format!("must be ≥ 0, got {v}"))
    }
}

fn transform(c: &mut Ctx, t: &TransformDef) -> Result<(), Invalid> {
    c.at("transform", |c| {
        finite(c, "translate", &t.translate)?;
        finite(c, "rotate_deg", &t.rotate_deg)?;
        finite(c, "scale", &t.scale)?;
        if t.scale.iter().any(|&s| s <= 0.0) {
            return c.fail_at("scale", "scale factors must be > 0");
        }
        Ok(())
    })
}

fn shape(c: &mut Ctx, s: &ShapeDef) -> Result<(), Invalid> {
    c.at("shape", |c| match s {
        ShapeDef::Sphere { radius } => positive(c, "radius", *radius),
        ShapeDef::Ellipsoid { radii } => radii.iter().try_for_each(|&r| positive(c, "radii", r)),
        ShapeDef::Cylinder { radius } => positive(c, "radius", *radius),
        ShapeDef::Cone { half_angle_deg } => {
            positive(c, "half_angle_deg", *half_angle_deg)?;
            if *half_angle_deg >= 90.0 {
                return c.fail_at("half_angle_deg", "must be < 90");
            }
            Ok(())
        }
        ShapeDef::Paraboloid { focal_length } => positive(c, "focal_length", *focal_length),
        ShapeDef::Plane { normal, offset } => {
            direction(c, "normal", normal)?;
            finite(c, "offset", &[*offset])
        }
        ShapeDef::Raw { coefficients } => {
            finite(c, "coefficients", coefficients)?;
            if coefficients.iter().all(|&k| k == 0.0) {
                return c.fail_at("coefficients", "all coefficients are zero");
            }
            Ok(())
        }
    })
}

pub(crate) fn validate(def: &SceneDef) -> Result<(), Invalid> {
    let mut c = Ctx { path: Vec::new() };
    let cam = &def.camera;
    c.at("camera", |c| {
        finite(c, "eye", &cam.eye)?;
        finite(c, "target", &cam.target)?;
        finite(c, "up", &cam.up)?;
        finite(c, "fov_deg", &[cam.fov_deg])?;
        if !(cam.fov_deg > 0.0 && cam.fov_deg < 180.0) {
            return c.fail_at(
                "fov_deg",
                format!("must be in (0, 180), got {}", cam.fov_deg),
            );
        }
        positive(c, "near", cam.near)?;
        positive(c, "far", cam.far)?;
        if cam.near >= cam.far {
            return c.fail_at(
                "far",
                format!("far ({}) must be greater than near ({})", cam.far, cam.near),
            );
        }
        for (f, v) in [("width", cam.width), ("height", cam.height)] {
            if v == 0 || v > MAX_RESOLUTION {
                return c.fail_at(f, format!("must be in 1..={MAX_RESOLUTION}, got {v}"));
            }
        }
        if DVec3::from(cam.eye) == DVec3::from(cam.target) {
            return c.fail_at("target", "target coincides with eye");
        }
        let fwd = DVec3::from(cam.target) - DVec3::from(cam.eye);
        if fwd.try_normalize().is_none() {
            return c.fail_at(
                "target",
                "target is too far from (or too near to) the eye to normalise the view direction in f64",
            );
        }
        if fwd
            .normalize()
            .cross(DVec3::from(cam.up).normalize_or_zero())
            .length()
            < 1e-9
        {
            return c.fail_at("up", "up is zero or parallel to the view direction");
        }
        Ok(())
    })?;
    colour(&c, "background", &def.background)?;
    c.at("lights", |c| {
        for (i, l) in def.lights.iter().enumerate() {
            c.idx(i, |c| match l {
                LightDef::Directional { direction, color } => {
                    self::direction(c, "direction", direction)?;
                    colour(c, "color", color)
                }
                LightDef::Point { position, color } => {
                    finite(c, "position", position)?;
                    colour(c, "color", color)
                }
            })?;
        }
        Ok(())
    })?;
    let mut names: Vec<&str> = Vec::new();
    c.at("textures", |c| {
        for (i, t) in def.textures.iter().enumerate() {
            c.idx(i, |c| {
                if names.contains(&t.name.as_str()) {
                    return c.fail_at("name", format!("texture name `{}` is used twice", t.name.escape_debug()));
                }
                names.push(&t.name);
                transform(c, &t.transform)?;
                c.at("source", |c| match &t.source {
                    TextureSource::Noise {
                        size,
                        octaves,
                        cells,
                        ..
                    } => {
                        for &n in size {
                            if n == 0 || n > MAX_TEXTURE_SIDE || !n.is_power_of_two() {
                                return c.fail_at(
                                    "size",
                                    format!("each side must be a power of two in 1..={MAX_TEXTURE_SIDE}, got {n}"),
                                );
                            }
                        }
                        if size.iter().map(|&n| n as u64).product::<u64>() > MAX_TEXELS {
                            return c.fail_at("size", format!("more than {MAX_TEXELS} texels"));
                        }
                        if *octaves == 0 || *octaves > 8 {
                            return c.fail_at("octaves", "must be in 1..=8");
                        }
                        if *cells == 0 || !cells.is_power_of_two() {
                            return c.fail_at("cells", "must be a power of two ≥ 1");
                        }
                        Ok(())
                    }
                    TextureSource::Images { files } => {
                        if files.is_empty() || files.len() > MAX_TEXTURE_SIDE as usize {
                            return c.fail_at("files", format!("need 1..={MAX_TEXTURE_SIDE} layer images"));
                        }
                        Ok(())
                    }
                })
            })?;
        }
        Ok(())
    })?;
    if def.objects.len() > MAX_OBJECTS {
        return c.fail_at(
            "objects",
            format!("at most {MAX_OBJECTS} objects, got {}", def.objects.len()),
        );
    }
    c.at("objects", |c| {
        for (i, o) in def.objects.iter().enumerate() {
            c.idx(i, |c| {
                shape(c, &o.shape)?;
                transform(c, &o.transform)?;
                if o.perturbations.len() > MAX_PERTURBATIONS {
                    return c.fail_at(
                        "perturbations",
                        format!("at most {MAX_PERTURBATIONS} perturbations"),
                    );
                }
                c.at("perturbations", |c| {
                    for (k, p) in o.perturbations.iter().enumerate() {
                        c.idx(k, |c| {
                            shape(c, &p.shape)?;
                            transform(c, &p.transform)?;
                            finite(c, "amplitude", &[p.amplitude])
                        })?;
                    }
                    Ok(())
                })?;
                c.at("material", |c| match &o.material {
                    MaterialDef::Opaque {
                        color,
                        ambient,
                        diffuse,
                        specular,
                        shininess,
                    } => {
                        colour(c, "color", color)?;
                        factor(c, "ambient", *ambient)?;
                        factor(c, "diffuse", *diffuse)?;
                        factor(c, "specular", *specular)?;
                        nonneg(c, "shininess", *shininess)
                    }
                    MaterialDef::Translucent {
                        color,
                        density,
                        texture,
                        ..
                    } => {
                        colour(c, "color", color)?;
                        factor(c, "density", *density)?;
                        if let Some(t) = texture {
                            if !def.textures.iter().any(|d| &d.name == t) {
                                return c.fail_at(
                                    "texture",
                                    format!("no texture named `{}`", t.escape_debug()),
                                );
                            }
                        }
                        Ok(())
                    }
                })
            })?;
        }
        Ok(())
    })
}

/// Opens a layer image: at most the input limit in bytes and [`MAX_TEXTURE_SIDE`] texels a
/// side by its header, checked before it is decoded (a small file cannot claim a huge
/// image and take the memory).
fn open_layer(path: &Path) -> Result<image::DynamicImage, String> {
    let limit = crate::input::input_limit();
    let len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    if len > limit {
        return Err(format!(
            "{len} bytes, larger than the input limit of {limit} bytes (--max-input-mb raises it)"
        ));
    }
    let mut r = image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| e.to_string())?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(256 << 20);
    r.limits(limits);
    r.decode().map_err(|e| e.to_string())
}

fn load_layers(c: &Ctx, base: &Path, files: &[String]) -> Result<Level, Invalid> {
    let mut dims = None;
    let mut texels = Vec::new();
    for (i, f) in files.iter().enumerate() {
        let path = crate::resolve_path(base, f);
        let fail = |msg: String| {
            let mut p = c.path.clone();
            p.push(Seg::Field("files".into()));
            p.push(Seg::Index(i));
            Err(Invalid { path: p, msg })
        };
        let img = match open_layer(&path) {
            Ok(img) => img.to_rgb32f(),
            Err(e) => {
                return fail(format!(
                    "cannot read image {}: {}",
                    path.display().to_string().escape_debug(),
                    crate::input::truncate(&e).escape_debug()
                ))
            }
        };
        let (w, h) = img.dimensions();
        if !w.is_power_of_two()
            || !h.is_power_of_two()
            || w > MAX_TEXTURE_SIDE
            || h > MAX_TEXTURE_SIDE
        {
            return fail(format!(
                "image is {w}×{h}; sides must be powers of two ≤ {MAX_TEXTURE_SIDE}"
            ));
        }
        if w as u64 * h as u64 * files.len() as u64 > MAX_TEXELS {
            // Checked at the first layer, before the other layers are read into memory.
            return fail(format!(
                "{} layers of {w}×{h} are more than {MAX_TEXELS} texels",
                files.len()
            ));
        }
        match dims {
            None => dims = Some((w, h)),
            Some(d) if d != (w, h) => {
                return fail(format!(
                    "image is {w}×{h} but the first layer is {}×{}",
                    d.0, d.1
                ))
            }
            _ => {}
        }
        // Row 0 of an image is its top: store it at the largest y so that +y is up.
        for y in (0..h).rev() {
            for x in 0..w {
                let p = img.get_pixel(x, y).0;
                texels.push(p);
            }
        }
    }
    let (w, h) = dims.unwrap_or((1, 1));
    if !files.len().is_power_of_two() {
        return c.fail_at("files", "the number of layers must be a power of two");
    }
    Ok(Level {
        dims: [w as usize, h as usize, files.len()],
        texels,
    })
}

/// The shape's quadric under `m`, or an error at `path` when f64 cannot hold it: the transform
/// is singular to working precision, or a coefficient overflows or they all underflow (finite
/// inputs such as a radius of 1e200 or a scale of 1e-300 do that).
fn resolved_quadric(shape: &ShapeDef, m: &glam::DMat4, path: Vec<Seg>) -> Result<Quadric, Invalid> {
    let q = Quadric::from_shape(shape).transformed(m);
    match q {
        Some(q)
            if q.coefficients().iter().all(|k| k.is_finite())
                && q.coefficients().iter().any(|&k| k != 0.0) =>
        {
            Ok(q)
        }
        _ => Err(Invalid {
            path,
            msg: "the shape under its transform is not representable in f64 (sizes or scale \
                  factors too extreme)"
                .into(),
        }),
    }
}

fn perturbation(
    obj_m: &glam::DMat4,
    p: &PerturbationDef,
    path: Vec<Seg>,
) -> Result<Perturbation, Invalid> {
    let m = *obj_m * transform_matrix(&p.transform);
    Ok(Perturbation {
        q: resolved_quadric(&p.shape, &m, path)?,
        amplitude: p.amplitude,
        centre: m.transform_point3(DVec3::ZERO),
    })
}

/// Which textures [`resolve`] builds (their MIP pyramids and, for noise, their texels).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Build {
    /// Those an object uses; the others are [`Texture::unbuilt`] (never sampled).
    Used,
    /// None (`vvsim check`): image layers are still read, to check them.
    Nothing,
}

pub(crate) fn resolve(def: SceneDef, base: &Path, build: Build) -> Result<Scene, Invalid> {
    let camera = Camera::new(&def.camera).map_err(|e| {
        let crate::camera::CameraError::Degenerate(m) = e;
        Invalid {
            path: vec![Seg::Field("camera".into())],
            msg: m.to_string(),
        }
    })?;
    let mut textures = Vec::new();
    for (i, t) in def.textures.iter().enumerate() {
        let mut c = Ctx {
            path: vec![
                Seg::Field("textures".into()),
                Seg::Index(i),
                Seg::Field("source".into()),
            ],
        };
        let used = build == Build::Used
            && def.objects.iter().any(|o| {
                matches!(&o.material, MaterialDef::Translucent { texture: Some(n), .. } if n == &t.name)
            });
        let level = match &t.source {
            TextureSource::Noise { size, .. } if !used => Err(size.map(|n| n as usize)),
            TextureSource::Noise {
                seed,
                size,
                octaves,
                cells,
            } => Ok(noise_level(
                *seed,
                size.map(|n| n as usize),
                *octaves,
                *cells,
            )),
            TextureSource::Images { files } => {
                let l = load_layers(&c, base, files)?;
                if used {
                    Ok(l)
                } else {
                    Err(l.dims)
                }
            }
        };
        c.path.clear();
        let (m, name) = (transform_matrix(&t.transform), t.name.clone());
        let tex = match level {
            Ok(level) => Texture::new(name, m, t.parameterization, t.filter, level),
            Err(dims) => Texture::unbuilt(name, m, t.parameterization, t.filter, dims),
        };
        // A scale such as 1e-300 or 1e300 leaves no usable inverse or texel size in f64; the
        // samples would be NaN.
        let usable =
            tex.world_to_tex.is_finite() && tex.texel_world.is_finite() && tex.texel_world > 0.0;
        if !usable {
            return Err(Invalid {
                path: vec![
                    Seg::Field("textures".into()),
                    Seg::Index(i),
                    Seg::Field("transform".into()),
                ],
                msg: "the texture transform is not invertible in f64 (scale factors too extreme)"
                    .into(),
            });
        }
        textures.push(tex);
    }
    let lights = def
        .lights
        .iter()
        .map(|l| match *l {
            LightDef::Directional { direction, color } => Light::Directional {
                to_light: -DVec3::from(direction).normalize(),
                color: DVec3::from(color),
            },
            LightDef::Point { position, color } => Light::Point {
                position: DVec3::from(position),
                color: DVec3::from(color),
            },
        })
        .collect();
    let objects: Vec<Object> = def
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let at = |tail: &[Seg]| {
                let mut p = vec![Seg::Field("objects".into()), Seg::Index(i)];
                p.extend_from_slice(tail);
                p
            };
            let m = transform_matrix(&o.transform);
            // Blame the transform only if the file has one; else the shape's own sizes.
            let blame = if o.transform == TransformDef::default() {
                "shape"
            } else {
                "transform"
            };
            let base = resolved_quadric(&o.shape, &m, at(&[Seg::Field(blame.into())]))?;
            let material = match &o.material {
                MaterialDef::Opaque {
                    color,
                    ambient,
                    diffuse,
                    specular,
                    shininess,
                } => Material::Opaque {
                    color: DVec3::from(*color),
                    ambient: *ambient,
                    diffuse: *diffuse,
                    specular: *specular,
                    shininess: *shininess,
                },
                MaterialDef::Translucent {
                    color,
                    density,
                    texture,
                    opacity,
                } => Material::Translucent {
                    color: DVec3::from(*color),
                    density: *density,
                    texture: texture
                        .as_ref()
                        .and_then(|n| def.textures.iter().position(|t| &t.name == n)),
                    opacity: *opacity,
                },
            };
            Ok(Object {
                name: o.name.clone(),
                form: FreeForm {
                    base,
                    perturbations: o
                        .perturbations
                        .iter()
                        .enumerate()
                        .map(|(k, p)| {
                            let blame = if p.transform == TransformDef::default() {
                                "shape"
                            } else {
                                "transform"
                            };
                            let tail = [
                                Seg::Field("perturbations".into()),
                                Seg::Index(k),
                                Seg::Field(blame.into()),
                            ];
                            perturbation(&m, p, at(&tail))
                        })
                        .collect::<Result<_, _>>()?,
                },
                material,
            })
        })
        .collect::<Result<_, Invalid>>()?;
    let camera = if def.camera.fit_depth {
        crate::window::fit(&def.camera, camera, &objects[..])
    } else {
        camera
    };
    Ok(Scene {
        background: DVec3::from(def.background),
        camera,
        lights,
        objects,
        textures,
        def,
    })
}
