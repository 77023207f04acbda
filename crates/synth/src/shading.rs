//! Colours: per-view lighting, material shading with procedural texture, the greenhouse
//! backdrop, and the camera's exposure, white balance and sensor noise.
//!
//! All shading is in linear RGB; [`to_srgb8`] applies the sRGB transfer curve at the end.
//! Lighting model: hemispherical ambient (sky above, bright foil bounce below) + a sun
//! (Lambert, optional cast shadows from the renderer) + Blinn-Phong highlights on tomatoes
//! and, faintly, leaves; leaves also transmit some sunlight when lit from behind.
//! The textures (leaf veins and mottling, fruit tint and green shoulders, dirty foil, roof
//! bars) exist so that a network cannot find tomatoes by a flat colour.

use rand::{Rng, RngExt};

use crate::primitive::V3;
use crate::scene::Material;

/// Per-view illumination and camera response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector towards the sun (world frame).
    pub sun_dir: V3,
    /// Sun irradiance, linear RGB.
    pub sun: V3,
    /// Ambient light from the sky (surfaces facing up) and from the ground foil (facing down).
    pub sky: V3,
    pub ground: V3,
    /// Exposure multiplier and per-channel white-balance gains.
    pub exposure: f32,
    pub white_balance: V3,
    /// Standard deviation of the additive sensor noise, in 8-bit steps.
    pub sensor_noise: f32,
    /// Seed of the sensor noise pattern.
    pub seed: u32,
}

impl Lighting {
    /// A fixed, neutral light (tests, docs).
    pub fn neutral() -> Self {
        Self {
            sun_dir: V3::new(0.35, -0.45, 0.82).normalize(),
            sun: V3::new(1.0, 0.97, 0.92) * 0.55,
            sky: V3::new(0.62, 0.65, 0.70),
            ground: V3::new(0.42, 0.42, 0.41),
            exposure: 1.0,
            white_balance: V3::new(1.0, 1.0, 1.0),
            sensor_noise: 0.0,
            seed: 0,
        }
    }

    /// A random light: sun elevation 25-80 deg at any azimuth (greenhouse glass diffuses it:
    /// intensity 0.3-0.75), ambient 0.5-0.8, exposure 0.8-1.2, white balance +-6 %, sensor
    /// noise 1-3 steps.
    pub fn random(rng: &mut impl Rng) -> Self {
        let el = (25.0 + 55.0 * rng.random::<f32>()).to_radians();
        let az = rng.random::<f32>() * std::f32::consts::TAU;
        let sun_dir = V3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let warm = 0.06 * rng.random::<f32>();
        let sun = V3::new(1.0 + warm, 0.98, 0.93 - warm) * (0.3 + 0.45 * rng.random::<f32>());
        let amb = 0.5 + 0.3 * rng.random::<f32>();
        let sky = V3::new(0.93, 0.98, 1.08) * amb;
        let ground = V3::new(1.0, 1.0, 0.97) * (amb * (0.55 + 0.3 * rng.random::<f32>()));
        let white_balance = V3::new(
            0.94 + 0.12 * rng.random::<f32>(),
            1.0,
            0.94 + 0.12 * rng.random::<f32>(),
        );
        let exposure = 0.8 + 0.4 * rng.random::<f32>();
        let sensor_noise = 1.0 + 2.0 * rng.random::<f32>();
        let seed = rng.random::<u32>();
        Self {
            sun_dir,
            sun,
            sky,
            ground,
            exposure,
            white_balance,
            sensor_noise,
            seed,
        }
    }

    /// [`Lighting::random`] from a seed.
    pub fn seeded(seed: u64) -> Self {
        use rand::SeedableRng;
        Self::random(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }

    /// Hemispherical ambient for a surface normal `n`.
    #[inline]
    pub fn ambient(&self, n: &V3) -> V3 {
        let w = 0.5 + 0.5 * n.z;
        self.ground * (1.0 - w) + self.sky * w
    }
}

/// 32-bit integer hash of a value and a seed.
#[inline]
pub fn hash_u32(x: u32, seed: u32) -> u32 {
    let mut h = x.wrapping_mul(0x8da6_b343) ^ seed.wrapping_mul(0x1656_67b1);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// Integer hash -> [0, 1).
#[inline]
pub fn hash01(x: i32, y: i32, z: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f)
        ^ seed.wrapping_mul(0x1656_67b1);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^= h >> 15;
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// `floor` as integer and fraction. Inline arithmetic: on baseline x86-64 (no SSE4.1)
/// `f32::floor` is a libm call, which showed up at 2 % of a render.
#[inline(always)]
fn floor_frac(x: f32) -> (i32, f32) {
    let t = x as i32;
    let i = if (t as f32) > x { t - 1 } else { t };
    (i, x - i as f32)
}

/// `x mod 1` in [0, 1) (inline, see [`floor_frac`]).
#[inline(always)]
pub fn fract01(x: f32) -> f32 {
    floor_frac(x).1
}

/// Trilinear value noise in [0, 1] with smoothstep weights.
#[inline]
pub fn value_noise(p: V3, seed: u32) -> f32 {
    let ((ix, fx), (iy, fy), (iz, fz)) = (floor_frac(p.x), floor_frac(p.y), floor_frac(p.z));
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (wx, wy, wz) = (s(fx), s(fy), s(fz));
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let h = |dx, dy, dz| hash01(ix + dx, iy + dy, iz + dz, seed);
    let x00 = lerp(h(0, 0, 0), h(1, 0, 0), wx);
    let x10 = lerp(h(0, 1, 0), h(1, 1, 0), wx);
    let x01 = lerp(h(0, 0, 1), h(1, 0, 1), wx);
    let x11 = lerp(h(0, 1, 1), h(1, 1, 1), wx);
    lerp(lerp(x00, x10, wy), lerp(x01, x11, wy), wz)
}

/// Bilinear value noise in [0, 1] (surfaces with their own 2D coordinates: half the cost
/// of [`value_noise`]).
#[inline]
pub fn value_noise2(x: f32, y: f32, seed: u32) -> f32 {
    let ((ix, fx), (iy, fy)) = (floor_frac(x), floor_frac(y));
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (wx, wy) = (s(fx), s(fy));
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let h = |dx, dy| hash01(ix + dx, iy + dy, 0, seed);
    lerp(lerp(h(0, 0), h(1, 0), wx), lerp(h(0, 1), h(1, 1), wx), wy)
}

/// Two-octave fractal noise in [0, 1].
#[inline]
pub fn fbm2(p: V3, seed: u32) -> f32 {
    (value_noise(p, seed) * 2.0 + value_noise(p * 2.7, seed ^ 0x55)) / 3.0
}

/// Two-octave 2D fractal noise in [0, 1].
#[inline]
pub fn fbm2_2d(x: f32, y: f32, seed: u32) -> f32 {
    (value_noise2(x, y, seed) * 2.0 + value_noise2(x * 2.7, y * 2.7, seed ^ 0x55)) / 3.0
}

/// Colour of a tomato skin of `ripeness` (0 green .. 1 red), linear RGB.
pub fn ripeness_colour(ripeness: f32) -> V3 {
    // Green, breaker (yellow-green), turning (orange), light red, red.
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [0.13, 0.30, 0.05]),
        (0.3, [0.36, 0.40, 0.06]),
        (0.5, [0.72, 0.32, 0.04]),
        (0.72, [0.72, 0.10, 0.03]),
        (1.0, [0.60, 0.03, 0.018]),
    ];
    let r = ripeness.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if r <= b {
            let t = (r - a) / (b - a);
            return V3::from(ca) * (1.0 - t) + V3::from(cb) * t;
        }
    }
    V3::from(STOPS[4].1)
}

/// Everything [`shade`] needs about a surface point.
pub struct ShadePoint {
    pub material: Material,
    pub seed: u32,
    /// World position.
    pub p: V3,
    /// Geometric unit normal (any orientation for triangles).
    pub n: V3,
    /// Unit direction from the point to the camera.
    pub to_eye: V3,
    /// Texture coordinates (leaflets).
    pub uv: [f32; 2],
    /// Whether the triangle normal was stored facing the organ's upper side.
    pub two_sided: bool,
    /// Sun visibility 0..1 (cast shadows), 1 without shadows.
    pub sun_visible: f32,
}

/// Linear RGB radiance of a surface point.
pub fn shade(sp: &ShadePoint, light: &Lighting) -> V3 {
    // Two-sided surfaces face the viewer; remember which side we see.
    let mut n = sp.n;
    let mut front = true;
    if sp.two_sided && n.dot(&sp.to_eye) < 0.0 {
        n = -n;
        front = false;
    }
    let ndl = n.dot(&light.sun_dir);
    let sun = light.sun * (ndl.max(0.0) * sp.sun_visible);
    let amb = light.ambient(&n);
    let diffuse_light = amb + sun;
    let h = (light.sun_dir + sp.to_eye).normalize();
    // Integer exponents: `powi` with a constant compiles to a few multiplications.
    let spec = |ks: f32, power: i32| {
        if ndl <= 0.0 {
            0.0
        } else {
            ks * n.dot(&h).max(0.0).powi(power) * sp.sun_visible
        }
    };
    match sp.material {
        Material::Leaf { age, tint } => {
            let upper = V3::new(0.045, 0.135, 0.025);
            let lower = V3::new(0.100, 0.195, 0.070);
            let mut base = if front { upper } else { lower };
            // Young leaves are brighter and yellower-green, old ones duller and olive.
            let young = V3::new(0.065, 0.175, 0.030);
            let old = V3::new(0.070, 0.105, 0.025);
            let a = age.clamp(0.0, 1.0);
            let tone = young * (1.0 - a) + old * a;
            base = base * 0.6 + tone * 0.4;
            base *= 1.0 + 0.14 * tint;
            base.x *= 1.0 + 0.25 * tint.abs() * a;
            // Veins: a light midrib and slanted lateral veins, from the blade coordinates.
            let [u, v] = sp.uv;
            let av = v.abs();
            let mut vein = 1.0;
            if av < 0.07 {
                vein = 1.45;
            } else if fract01(u * 9.0 - av * 2.2) < 0.07 && av < 0.85 {
                vein = 1.18;
            }
            let mottle = 0.82 + 0.36 * fbm2_2d(u * 9.0, v * 4.0, sp.seed);
            base *= vein * mottle;
            let mut c = base.component_mul(&diffuse_light);
            // Light through the blade when the sun is behind it.
            if ndl < 0.0 {
                let through = V3::new(0.12, 0.24, 0.02) * (-ndl * 0.55 * sp.sun_visible);
                c += through.component_mul(&light.sun);
            }
            c + light.sun * spec(if front { 0.05 } else { 0.01 }, 18)
        }
        Material::Stem { age } => {
            let young = V3::new(0.080, 0.175, 0.040);
            let old = V3::new(0.095, 0.135, 0.045);
            let a = age.clamp(0.0, 1.0);
            let base =
                (young * (1.0 - a) + old * a) * (0.85 + 0.3 * value_noise(sp.p * 220.0, sp.seed));
            base.component_mul(&diffuse_light) + light.sun * spec(0.03, 12)
        }
        Material::Tomato { ripeness, tint } => {
            let mut base = ripeness_colour(ripeness + 0.06 * tint);
            // Green shoulders around the calyx on fruit that is not fully ripe.
            let shoulder = ((n.z - 0.55) / 0.4).clamp(0.0, 1.0) * (1.0 - ripeness).clamp(0.0, 0.6);
            base = base * (1.0 - shoulder) + V3::new(0.10, 0.22, 0.04) * shoulder;
            base *= 0.93 + 0.14 * value_noise(sp.p * 90.0, sp.seed);
            let c = base.component_mul(&diffuse_light);
            // Wet, waxy skin: a sharp highlight and a broad sheen.
            let highlight = spec(0.55, 80) + spec(0.06, 9);
            c + light.sun * highlight
                + light.sky * (0.04 * (1.0 - n.dot(&sp.to_eye).max(0.0)).powi(3))
        }
        Material::Calyx => {
            let base =
                V3::new(0.045, 0.12, 0.025) * (0.85 + 0.3 * value_noise(sp.p * 400.0, sp.seed));
            base.component_mul(&diffuse_light)
        }
        Material::Floor => {
            let dirt = fbm2_2d(sp.p.x * 2.5, sp.p.y * 2.5, 11);
            let grain = value_noise2(sp.p.x * 40.0, sp.p.y * 40.0, 12);
            let foil = V3::new(0.60, 0.61, 0.60) * (0.88 + 0.12 * grain);
            let soil = V3::new(0.20, 0.17, 0.13);
            let m = ((dirt - 0.55) * 3.0).clamp(0.0, 0.7);
            let base = foil * (1.0 - m) + soil * m;
            base.component_mul(&diffuse_light) + light.sun * spec(0.08 * (1.0 - m), 30)
        }
        Material::Rockwool => {
            let base = V3::new(0.62, 0.62, 0.60) * (0.9 + 0.1 * value_noise(sp.p * 60.0, sp.seed));
            base.component_mul(&diffuse_light)
        }
        Material::Twine => V3::new(0.55, 0.52, 0.42).component_mul(&diffuse_light),
    }
}

/// The greenhouse seen where a ray hits nothing: glass roof with its bars above, hazy
/// distant crop rows at the horizon, grey ground below (if there is no floor).
pub fn environment(origin: &V3, dir: &V3, light: &Lighting) -> V3 {
    let el = dir.z;
    let brightness = light.sky * 1.25 + light.sun * 0.3;
    if el > 0.12 {
        // Roof plane 5 m above the floor: bars every 0.8 m one way, trusses every 4 m.
        let h = (5.0 - origin.z).max(0.5) / el;
        let x = origin.x + dir.x * h;
        let y = origin.y + dir.y * h;
        let glass = V3::new(0.82, 0.86, 0.90) * (0.85 + 0.15 * value_noise2(x * 0.4, y * 0.4, 21));
        let bar = fract01(x / 0.8) < 0.025 || fract01(y / 4.0) < 0.012;
        let c = if bar {
            V3::new(0.40, 0.41, 0.42)
        } else {
            glass
        };
        // The roof fades into haze towards the horizon.
        let haze = ((0.35 - el) / 0.23).clamp(0.0, 1.0);
        let c = c * (1.0 - haze) + V3::new(0.55, 0.58, 0.58) * haze;
        return c.component_mul(&brightness);
    }
    if el > -0.02 {
        // Distant rows of crop: dark green, vertical structure, lighter haze at the top.
        let az = dir.y.atan2(dir.x);
        let stripes = fbm2_2d(az * 40.0, el * 25.0, 31);
        let crop = V3::new(0.05, 0.085, 0.04) * (0.6 + 0.8 * stripes);
        let t = ((el + 0.02) / 0.14).clamp(0.0, 1.0);
        let c = crop * (1.0 - t) + V3::new(0.45, 0.48, 0.47) * t;
        return c.component_mul(&brightness);
    }
    V3::new(0.35, 0.35, 0.34).component_mul(&brightness)
}

/// Linear [0, 1] -> sRGB 8-bit, through a 4096-entry table.
pub struct SrgbTable([u8; 4096]);

impl SrgbTable {
    pub fn new() -> Self {
        let mut t = [0u8; 4096];
        for (i, v) in t.iter_mut().enumerate() {
            let x = i as f64 / 4095.0;
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            *v = (s * 255.0).round().clamp(0.0, 255.0) as u8;
        }
        Self(t)
    }
    #[inline]
    pub fn encode(&self, linear: f32) -> u8 {
        let i = (linear.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize;
        self.0[i.min(4095)]
    }
}

impl Default for SrgbTable {
    fn default() -> Self {
        Self::new()
    }
}

/// Camera response: exposure, white balance, sRGB encoding, then sensor noise (zero-mean,
/// deterministic per pixel and view).
#[inline]
pub fn to_srgb8(c: V3, light: &Lighting, table: &SrgbTable, pixel: u32) -> [u8; 3] {
    let c = c.component_mul(&light.white_balance) * light.exposure;
    let mut out = [table.encode(c.x), table.encode(c.y), table.encode(c.z)];
    if light.sensor_noise > 0.0 {
        // Two hashes give six 10-bit uniforms; pairs sum to a triangular distribution
        // (std = half-width / sqrt(6)).
        let h = [
            hash_u32(pixel, light.seed),
            hash_u32(pixel, light.seed ^ 0x5bd1_e995),
        ];
        for (k, o) in out.iter_mut().enumerate() {
            let bits = |j: usize| ((h[j / 3] >> (10 * (j % 3))) & 1023) as f32 * (1.0 / 1024.0);
            let n = bits(2 * k) + bits(2 * k + 1) - 1.0;
            let v = *o as f32 + n * light.sensor_noise * 2.449;
            *o = (v.clamp(0.0, 255.0) + 0.5) as u8;
        }
    }
    out
}
