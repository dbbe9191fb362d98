//! Pictures of a run: a PNG of one frame and an animated GIF of a short run, drawn by a small
//! software rasteriser (no system libraries, no fonts).
//!
//! The particles are projected orthographically onto a plane ([`View::XY`], [`View::XZ`],
//! [`View::YZ`]) or in a fixed isometric view of a z-up world ([`View::Isometric`]); the picture is
//! fitted to the bounding box of what is drawn (of every frame drawn, for a GIF, so the camera does
//! not move) with a margin, keeping the aspect ratio. On a white background come, in this order:
//! the triangles (filled, shaded by how squarely they face the viewer, far ones first), the springs
//! (lines, anti-aliased unless turned off) and the particles (discs; pinned ones in red).

use super::obj::{check_topology, point3, Frames, Topology};
use std::fs;
use std::io::{self, BufWriter};
use std::path::Path;

/// How the 3D positions are projected onto the picture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum View {
    /// looking down -z: right = +x, up = +y (the plane of a 2D run)
    #[default]
    XY,
    /// looking along +y: right = +x, up = +z (the front of a z-up world)
    XZ,
    /// looking along -x: right = +y, up = +z
    YZ,
    /// isometric view of a z-up world from the direction (1, -1, 1)
    Isometric,
}

impl View {
    /// Reads "xy", "xz", "yz" or "isometric".
    pub fn parse(name: &str) -> Option<View> {
        match name {
            "xy" => Some(View::XY),
            "xz" => Some(View::XZ),
            "yz" => Some(View::YZ),
            "isometric" | "iso" => Some(View::Isometric),
            _ => None,
        }
    }

    /// `(screen x, screen y, depth)` of a point; larger depth is nearer the viewer.
    pub fn project(self, p: [f64; 3]) -> [f64; 3] {
        match self {
            View::XY => [p[0], p[1], p[2]],
            View::XZ => [p[0], p[2], -p[1]],
            View::YZ => [p[1], p[2], p[0]],
            View::Isometric => {
                let (s2, s3, s6) = (2f64.sqrt(), 3f64.sqrt(), 6f64.sqrt());
                [
                    (p[0] + p[1]) / s2,
                    (-p[0] + p[1] + 2.0 * p[2]) / s6,
                    (p[0] - p[1] + p[2]) / s3,
                ]
            }
        }
    }

    /// The unit vector towards the viewer.
    pub fn towards_viewer(self) -> [f64; 3] {
        match self {
            View::XY => [0.0, 0.0, 1.0],
            View::XZ => [0.0, -1.0, 0.0],
            View::YZ => [1.0, 0.0, 0.0],
            View::Isometric => {
                let s3 = 3f64.sqrt();
                [1.0 / s3, -1.0 / s3, 1.0 / s3]
            }
        }
    }
}

/// An RGB colour.
pub type Rgb = [u8; 3];

/// How a picture is drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// width (pixels)
    pub width: u32,
    /// height (pixels)
    pub height: u32,
    /// projection
    pub view: View,
    /// empty border on each side, as a fraction of the picture's smaller side
    pub margin: f64,
    /// anti-aliased lines and discs (coverage-weighted); off gives hard edges
    pub antialias: bool,
    /// width of the spring lines (pixels)
    pub line_width: f64,
    /// radius of the particle discs (pixels; 0 draws none)
    pub point_radius: f64,
    /// draw the springs
    pub draw_lines: bool,
    /// draw the triangles
    pub draw_triangles: bool,
    /// background
    pub background: Rgb,
    /// spring colour
    pub line_color: Rgb,
    /// particle colour
    pub point_color: Rgb,
    /// triangle colour (facing the viewer; darker when seen edge-on)
    pub triangle_color: Rgb,
    /// colour of the particles listed in `highlight`
    pub highlight_color: Rgb,
    /// particles drawn in `highlight_color` (pinned particles, for example)
    pub highlight: Vec<usize>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 640,
            height: 480,
            view: View::XY,
            margin: 0.05,
            antialias: true,
            line_width: 1.0,
            point_radius: 2.0,
            draw_lines: true,
            draw_triangles: true,
            background: [255, 255, 255],
            line_color: [40, 40, 40],
            point_color: [20, 60, 170],
            triangle_color: [150, 195, 240],
            highlight_color: [220, 30, 30],
            highlight: Vec::new(),
        }
    }
}

impl RenderOptions {
    /// Default options with the given size and view.
    pub fn new(width: u32, height: u32, view: View) -> Self {
        RenderOptions {
            width,
            height,
            view,
            ..Default::default()
        }
    }
}

/// An RGB picture, row after row from the top, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// width (pixels)
    pub width: u32,
    /// height (pixels)
    pub height: u32,
    /// pixels
    pub rgb: Vec<u8>,
}

impl Picture {
    /// The pixel at column `x`, row `y` (from the top).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
    /// Number of pixels that differ from `c`.
    pub fn count_unlike(&self, c: Rgb) -> usize {
        self.rgb.chunks(3).filter(|p| p != &c).count()
    }
    /// Writes the picture as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> io::Result<()> {
        let w = BufWriter::new(fs::File::create(path)?);
        let mut enc = png::Encoder::new(w, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(io::Error::other)?;
        writer.write_image_data(&self.rgb).map_err(io::Error::other)?;
        writer.finish().map_err(io::Error::other)
    }
}

/// The screen-space box a picture shows: `(min x, min y, max x, max y)` in projected units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    /// lower corner
    pub lo: [f64; 2],
    /// upper corner
    pub hi: [f64; 2],
}

impl Fit {
    /// The box of the projections of the particles of frames `which` of `frames` (all particles:
    /// the points and the ends of everything drawn).
    pub fn of_frames(frames: &Frames, which: &[usize], view: View) -> Fit {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for &r in which {
            for p in 0..frames.n_particles() {
                let q = view.project(frames.point(r, p));
                for k in 0..2 {
                    if q[k].is_finite() {
                        lo[k] = lo[k].min(q[k]);
                        hi[k] = hi[k].max(q[k]);
                    }
                }
            }
        }
        if !(lo[0] <= hi[0] && lo[1] <= hi[1]) {
            return Fit {
                lo: [-1.0, -1.0],
                hi: [1.0, 1.0],
            };
        }
        Fit { lo, hi }
    }

    /// The map from projected coordinates to pixels: `(scale, offset x, offset y)` with
    /// `px = ox + scale sx`, `py = oy - scale sy` (rows grow downwards).
    fn transform(&self, opts: &RenderOptions) -> (f64, f64, f64) {
        let (w, h) = (opts.width as f64, opts.height as f64);
        let m = opts.margin.clamp(0.0, 0.45) * w.min(h);
        let (aw, ah) = ((w - 2.0 * m).max(1.0), (h - 2.0 * m).max(1.0));
        let (ex, ey) = (self.hi[0] - self.lo[0], self.hi[1] - self.lo[1]);
        let ext = ex.max(ey);
        let scale = if ext > 0.0 {
            (aw / ex.max(ext * 1e-9)).min(ah / ey.max(ext * 1e-9))
        } else {
            1.0
        };
        let (cx, cy) = (0.5 * (self.lo[0] + self.hi[0]), 0.5 * (self.lo[1] + self.hi[1]));
        (scale, 0.5 * w - scale * cx, 0.5 * h + scale * cy)
    }
}

/// The coverage of a pixel whose centre is at distance `d` from a shape of radius `r`: a one-pixel
/// ramp when antialiased (`aa`), else all or nothing.
fn coverage(d: f64, r: f64, aa: bool) -> f64 {
    if aa {
        (r + 0.5 - d).clamp(0.0, 1.0)
    } else if d <= r {
        1.0
    } else {
        0.0
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 3]>,
}

impl Canvas {
    fn new(w: usize, h: usize, bg: Rgb) -> Self {
        let c = [bg[0] as f32, bg[1] as f32, bg[2] as f32];
        Canvas {
            w,
            h,
            px: vec![c; w * h],
        }
    }
    #[inline]
    fn blend(&mut self, x: usize, y: usize, c: Rgb, a: f64) {
        if a <= 0.0 {
            return;
        }
        let a = a.min(1.0) as f32;
        let p = &mut self.px[y * self.w + x];
        for k in 0..3 {
            p[k] = p[k] * (1.0 - a) + c[k] as f32 * a;
        }
    }
    /// the pixel range covering `[lo, hi]` along an axis of `n` pixels
    fn range(lo: f64, hi: f64, n: usize) -> std::ops::Range<usize> {
        let a = lo.floor().max(0.0);
        let b = (hi.ceil() + 1.0).min(n as f64);
        if a.is_nan() || b.is_nan() || a >= b {
            return 0..0;
        }
        a as usize..b as usize
    }
    fn segment(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: Rgb, aa: bool) {
        let r = 0.5 * width.max(1.0);
        let pad = r + 1.0;
        let xs = Self::range(a[0].min(b[0]) - pad, a[0].max(b[0]) + pad, self.w);
        let ys = Self::range(a[1].min(b[1]) - pad, a[1].max(b[1]) + pad, self.h);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        for y in ys {
            for x in xs.clone() {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let t = if l2 > 0.0 {
                    (((px - a[0]) * dx + (py - a[1]) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - a[0] - t * dx, py - a[1] - t * dy);
                let d = (ex * ex + ey * ey).sqrt();
                self.blend(x, y, c, coverage(d, r, aa));
            }
        }
    }
    fn disc(&mut self, p: [f64; 2], r: f64, c: Rgb, aa: bool, alpha: f64) {
        let xs = Self::range(p[0] - r - 1.0, p[0] + r + 1.0, self.w);
        let ys = Self::range(p[1] - r - 1.0, p[1] + r + 1.0, self.h);
        for y in ys {
            for x in xs.clone() {
                let (dx, dy) = (x as f64 + 0.5 - p[0], y as f64 + 0.5 - p[1]);
                let d = (dx * dx + dy * dy).sqrt();
                self.blend(x, y, c, alpha * coverage(d, r, aa));
            }
        }
    }
    fn triangle(&mut self, a: [f64; 2], b: [f64; 2], c: [f64; 2], col: Rgb) {
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
        if area == 0.0 || !area.is_finite() {
            return;
        }
        let xs = Self::range(a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0]), self.w);
        let ys = Self::range(a[1].min(b[1]).min(c[1]), a[1].max(b[1]).max(c[1]), self.h);
        let edge = |p: [f64; 2], q: [f64; 2], x: f64, y: f64| {
            (q[0] - p[0]) * (y - p[1]) - (x - p[0]) * (q[1] - p[1])
        };
        for y in ys {
            for x in xs.clone() {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let (w0, w1, w2) = (edge(b, c, px, py), edge(c, a, px, py), edge(a, b, px, py));
                let inside = if area > 0.0 {
                    w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0
                } else {
                    w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0
                };
                if inside {
                    self.blend(x, y, col, 1.0);
                }
            }
        }
    }
    fn into_picture(self) -> Picture {
        let mut rgb = Vec::with_capacity(self.w * self.h * 3);
        for p in &self.px {
            for c in p {
                rgb.push(c.round().clamp(0.0, 255.0) as u8);
            }
        }
        Picture {
            width: self.w as u32,
            height: self.h as u32,
            rgb,
        }
    }
}

/// Draws positions `x` (`dim` per particle) with `topo` into a picture showing the box `fit`.
pub fn render_with_fit(x: &[f64], dim: usize, topo: &Topology, opts: &RenderOptions, fit: &Fit) -> Picture {
    render_aged(x, None, dim, topo, opts, fit)
}

/// [`render_with_fit`] with the particles' age fractions `ages` (scenes with emitters): each
/// particle in the colour and opacity of its age ([`super::age::style`]; empty slots not drawn).
pub fn render_aged(
    x: &[f64],
    ages: Option<&[f32]>,
    dim: usize,
    topo: &Topology,
    opts: &RenderOptions,
    fit: &Fit,
) -> Picture {
    let (w, h) = (opts.width.max(1) as usize, opts.height.max(1) as usize);
    let mut cv = Canvas::new(w, h, opts.background);
    let n = x.len() / dim;
    let (scale, ox, oy) = fit.transform(opts);
    let proj: Vec<[f64; 3]> = (0..n).map(|p| opts.view.project(point3(x, dim, p))).collect();
    let screen = |p: usize| [ox + scale * proj[p][0], oy - scale * proj[p][1]];
    let ok = |p: usize| p < n && proj[p].iter().all(|c| c.is_finite());
    if opts.draw_triangles && !topo.triangles.is_empty() {
        let eye = opts.view.towards_viewer();
        let mut order: Vec<(f64, usize)> = topo
            .triangles
            .iter()
            .enumerate()
            .filter(|(_, t)| t.iter().all(|&p| ok(p)))
            .map(|(i, t)| ((proj[t[0]][2] + proj[t[1]][2] + proj[t[2]][2]) / 3.0, i))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, i) in order {
            let t = topo.triangles[i];
            let (a, b, c) = (point3(x, dim, t[0]), point3(x, dim, t[1]), point3(x, dim, t[2]));
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let nrm = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
            let facing = if len > 0.0 {
                ((nrm[0] * eye[0] + nrm[1] * eye[1] + nrm[2] * eye[2]) / len).abs()
            } else {
                0.0
            };
            let shade = 0.55 + 0.45 * facing;
            let col = opts
                .triangle_color
                .map(|c| (c as f64 * shade).round().clamp(0.0, 255.0) as u8);
            cv.triangle(screen(t[0]), screen(t[1]), screen(t[2]), col);
        }
    }
    if opts.draw_lines {
        for l in &topo.lines {
            if ok(l[0]) && ok(l[1]) {
                cv.segment(
                    screen(l[0]),
                    screen(l[1]),
                    opts.line_width,
                    opts.line_color,
                    opts.antialias,
                );
            }
        }
    }
    if opts.point_radius > 0.0 {
        let mut hl = vec![false; n];
        for &p in &opts.highlight {
            if p < n {
                hl[p] = true;
            }
        }
        // plain particles first, highlighted ones on top
        for pass in [false, true] {
            let (r, c) = if pass {
                (opts.point_radius * 1.5, opts.highlight_color)
            } else {
                (opts.point_radius, opts.point_color)
            };
            for (p, &h) in hl.iter().enumerate() {
                if h != pass || !ok(p) {
                    continue;
                }
                let aged = ages.and_then(|a| a.get(p)).map(|&u| super::age::style(u, c));
                match aged {
                    None => cv.disc(screen(p), r, c, opts.antialias, 1.0),
                    Some(Some((col, alpha))) => cv.disc(screen(p), r, col, opts.antialias, alpha),
                    Some(None) => {} // an empty slot
                }
            }
        }
    }
    cv.into_picture()
}

/// Draws positions `x` (`dim` per particle) with `topo`, fitted to their own bounding box.
pub fn render(x: &[f64], dim: usize, topo: &Topology, opts: &RenderOptions) -> Picture {
    let t = [0.0];
    let frames = Frames::single(dim, &t, x);
    let fit = Fit::of_frames(&frames, &[0], opts.view);
    render_with_fit(x, dim, topo, opts, &fit)
}

/// Writes a PNG of positions `x` (`dim` per particle) with `topo` (see the module documentation).
pub fn write_png(
    path: &Path,
    x: &[f64],
    dim: usize,
    topo: &Topology,
    opts: &RenderOptions,
) -> io::Result<()> {
    check_topology(topo, x.len() / dim)?;
    render(x, dim, topo, opts).write_png(path)
}

/// Writes a PNG of frame `r` of `frames` (for example the last frame of a run).
pub fn write_png_frame(
    path: &Path,
    frames: &Frames,
    r: usize,
    topo: &Topology,
    opts: &RenderOptions,
) -> io::Result<()> {
    if r >= frames.len() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("frame {r} of {}", frames.len()),
        ));
    }
    let x = frames.frame(r);
    check_topology(topo, x.len() / frames.dim)?;
    let t = [frames.times[r]];
    let fit = Fit::of_frames(&Frames::single(frames.dim, &t, x), &[0], opts.view);
    render_aged(x, frames.ages(r), frames.dim, topo, opts, &fit).write_png(path)
}

/// Which frames an animated GIF shows and how fast.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GifOptions {
    /// a frame every `every` records (records 0, every, 2 every, ...)
    pub every: usize,
    /// at most this many frames (0: no cap)
    pub max_frames: usize,
    /// time each frame is shown (hundredths of a second)
    pub delay_cs: u16,
    /// play forever (otherwise once)
    pub repeat: bool,
}

impl Default for GifOptions {
    fn default() -> Self {
        GifOptions {
            every: 1,
            max_frames: 200,
            delay_cs: 4,
            repeat: true,
        }
    }
}

/// The fixed 256-colour palette of the GIFs: a 6x6x6 colour cube (indices 0..216) and 40 greys.
pub fn gif_palette() -> Vec<u8> {
    let mut pal = Vec::with_capacity(768);
    for r in 0..6u32 {
        for g in 0..6u32 {
            for b in 0..6u32 {
                pal.extend_from_slice(&[(r * 51) as u8, (g * 51) as u8, (b * 51) as u8]);
            }
        }
    }
    for k in 0..40u32 {
        let v = (k * 255 / 39) as u8;
        pal.extend_from_slice(&[v, v, v]);
    }
    pal
}

/// The palette index nearest to `c` among the cube colour and the grey nearest to it.
fn quantize(c: &[u8]) -> u8 {
    let q = |v: u8| ((v as u32 + 25) / 51).min(5);
    let (r, g, b) = (q(c[0]), q(c[1]), q(c[2]));
    let cube = (r * 36 + g * 6 + b) as u8;
    let d_cube = {
        let e = [
            c[0] as i32 - (r * 51) as i32,
            c[1] as i32 - (g * 51) as i32,
            c[2] as i32 - (b * 51) as i32,
        ];
        e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    };
    let mean = (c[0] as u32 + c[1] as u32 + c[2] as u32) / 3;
    let k = ((mean * 39 + 127) / 255).min(39);
    let v = (k * 255 / 39) as i32;
    let d_grey = (0..3).map(|i| (c[i] as i32 - v).pow(2)).sum::<i32>();
    if d_grey < d_cube {
        216 + k as u8
    } else {
        cube
    }
}

/// Writes an animated GIF of the frames `0, every, 2 every, ...` (at most `gif.max_frames`),
/// all fitted to one box so the camera stays still; returns the number of frames written.
pub fn write_gif(
    path: &Path,
    frames: &Frames,
    topo: &Topology,
    opts: &RenderOptions,
    gif: &GifOptions,
) -> io::Result<usize> {
    if opts.width > u16::MAX as u32 || opts.height > u16::MAX as u32 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "a GIF is at most 65535 pixels wide and high",
        ));
    }
    let which = frames.selection(gif.every, gif.max_frames);
    if which.is_empty() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "no frames to draw"));
    }
    check_topology(topo, frames.n_particles())?;
    let fit = Fit::of_frames(frames, &which, opts.view);
    let (w, h) = (opts.width.max(1) as u16, opts.height.max(1) as u16);
    let file = BufWriter::new(fs::File::create(path)?);
    let mut enc = ::gif::Encoder::new(file, w, h, &gif_palette()).map_err(io::Error::other)?;
    if gif.repeat {
        enc.set_repeat(::gif::Repeat::Infinite)
            .map_err(io::Error::other)?;
    }
    for &r in &which {
        let pic = render_aged(frames.frame(r), frames.ages(r), frames.dim, topo, opts, &fit);
        let idx: Vec<u8> = pic.rgb.chunks(3).map(quantize).collect();
        let mut frame = ::gif::Frame::from_indexed_pixels(w, h, idx, None);
        frame.delay = gif.delay_cs;
        enc.write_frame(&frame).map_err(io::Error::other)?;
    }
    Ok(which.len())
}
