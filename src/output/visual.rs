//! The pictures and frame files of one run, as the command line writes them
//! (`stiffbench run ... --frames obj|vtk --image FILE.png --gif FILE.gif --view xy|xz|yz|iso`) and
//! the experiment reports embed them: the topology comes from the system's force elements
//! ([`super::topology::topology_of`]), the fixed particles are highlighted.

use super::image::{write_gif, write_png_frame, GifOptions, RenderOptions, View};
use super::obj::{write_obj_sequence, Frames, Topology};
use super::topology::{fixed_particles, topology_of};
use super::vtk::write_vtk_series;
use crate::run::Outcome;
use crate::system::System;
use std::io;
use std::path::{Path, PathBuf};

/// The format of a frame sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameFormat {
    /// Wavefront OBJ, `frame_NNNNN.obj`
    Obj,
    /// legacy VTK polydata, `frame_NNNNN.vtk`
    Vtk,
}

impl FrameFormat {
    /// Reads "obj" or "vtk".
    pub fn parse(name: &str) -> Option<FrameFormat> {
        match name {
            "obj" => Some(FrameFormat::Obj),
            "vtk" => Some(FrameFormat::Vtk),
            _ => None,
        }
    }
}

/// What to write besides the run's tables.
#[derive(Clone, Debug, Default)]
pub struct VisualOptions {
    /// a frame sequence into this folder (every recorded state)
    pub frames: Option<(PathBuf, FrameFormat)>,
    /// a PNG of the final recorded state
    pub image: Option<PathBuf>,
    /// an animated GIF of the run (at most `max_gif_frames` frames, evenly spaced)
    pub gif: Option<PathBuf>,
    /// projection; `None`: `xy` in 2D, `xz` (the front of a z-up world) in 3D
    pub view: Option<View>,
    /// picture size (pixels); `None`: 640 x 480
    pub size: Option<(u32, u32)>,
}

/// The default view of a `dim`-dimensional scene: `XY` in 2D, `XZ` in 3D.
pub fn default_view(dim: usize) -> View {
    if dim == 2 {
        View::XY
    } else {
        View::XZ
    }
}

/// The render options of a scene's pictures: the view, the size, the fixed particles highlighted,
/// thinner lines and smaller discs on large scenes.
pub fn render_options(system: &System, view: View, size: (u32, u32)) -> RenderOptions {
    let mut opts = RenderOptions::new(size.0, size.1, view);
    opts.highlight = fixed_particles(system);
    let n = system.layout.n_bodies();
    if n > 400 {
        opts.point_radius = 1.0;
    } else if n <= 16 {
        opts.point_radius = 4.0;
        opts.line_width = 2.0;
    }
    if system.population.is_some() {
        // particle systems: discs coloured by age (`super::age`) need a few pixels to show it
        opts.point_radius = 2.5;
    }
    opts
}

/// Writes what `vis` asks for of `outcome` (which must have recorded its trajectory); returns the
/// files written (the frame folder counting as one entry per frame).
pub fn write_visuals(
    outcome: &Outcome,
    system: &System,
    dim: usize,
    vis: &VisualOptions,
) -> io::Result<Vec<PathBuf>> {
    write_visuals_with_bodies(outcome, system, dim, vis, &[])
}

/// [`write_visuals`] with the rigid bodies drawn as their meshes ([`super::body_visual`]).
pub fn write_visuals_with_bodies(
    outcome: &Outcome,
    system: &System,
    dim: usize,
    vis: &VisualOptions,
    bodies: &[crate::rigid::Body],
) -> io::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if vis.frames.is_none() && vis.image.is_none() && vis.gif.is_none() {
        return Ok(written);
    }
    let rec = &outcome.record;
    let meshed = super::body_visual::with_bodies(rec, &system.layout, bodies, &topology_of(system));
    let (mesh_x, mesh_topo) = match meshed {
        Some((x, t)) => (Some(x), Some(t)),
        None => (None, None),
    };
    let frames = match &mesh_x {
        Some(x) => Frames {
            dim,
            times: &rec.times,
            x,
            v: None,
            ages: None,
            ids: None,
        },
        None => Frames::from_record(rec, dim),
    };
    if frames.is_empty() || frames.nx() == 0 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the run recorded no states",
        ));
    }
    let topo: Topology = mesh_topo.unwrap_or_else(|| topology_of(system));
    let view = vis.view.unwrap_or_else(|| default_view(dim));
    let opts = render_options(system, view, vis.size.unwrap_or((640, 480)));
    if let Some((dir, format)) = &vis.frames {
        std::fs::create_dir_all(dir)?;
        let files = match format {
            FrameFormat::Obj => write_obj_sequence(dir, "frame", &frames, &topo, 1, 0)?,
            FrameFormat::Vtk => write_vtk_series(dir, "frame", &frames, &topo, 1, 0)?,
        };
        written.extend(files);
    }
    if let Some(path) = &vis.image {
        create_parent(path)?;
        write_png_frame(path, &frames, frames.len() - 1, &topo, &opts)?;
        written.push(path.clone());
    }
    if let Some(path) = &vis.gif {
        create_parent(path)?;
        let max = 120;
        let every = frames.len().div_ceil(max).max(1);
        let shown = frames.len().div_ceil(every);
        // about real time, between 1/50 s and 1/2 s a frame
        let span = frames.times[frames.len() - 1] - frames.times[0];
        let delay = if shown > 1 {
            (100.0 * span / (shown - 1) as f64).round().clamp(2.0, 50.0) as u16
        } else {
            10
        };
        write_gif(
            path,
            &frames,
            &topo,
            &opts,
            &GifOptions {
                every,
                max_frames: 0,
                delay_cs: delay,
                repeat: true,
            },
        )?;
        written.push(path.clone());
    }
    Ok(written)
}

fn create_parent(path: &Path) -> io::Result<()> {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => std::fs::create_dir_all(p),
        _ => Ok(()),
    }
}
