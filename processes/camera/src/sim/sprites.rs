//! Real pedestrians for the simulated view, cut out of a fixed-camera video (OpenCV's
//! `vtest.avi`) at start-up, so that real detectors see real people.
//!
//! 1. The background is the per-pixel median of frames sampled across the video.
//! 2. In each frame of a window, pixels far from the background form a mask; its connected
//!    components that have a person's proportions and stand apart from every other component
//!    are candidates.
//! 3. Candidates are linked frame to frame (nearest box of similar height) into tracks; the
//!    longest tracks become walk cycles. Each frame of a track is a sprite: the colour pixels of
//!    its box and its soft mask, mirrored if needed so that every track walks to the right.
//!
//! Extraction decodes about 1200 frames (a few seconds); the result is cached as PNG files
//! (colour and mask as BGRA) under the system's temporary directory, keyed by the video's path,
//! size and modification time and by [`EXTRACTION_VERSION`], so later starts load it at once.

use crate::SourceError;
use opencv::core::{self, Mat, Point, Rect, Scalar, Size, Vector, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::path::Path;

/// One person in one frame: the colour pixels of their box and a soft mask (0 = background,
/// 255 = person). The feet touch the bottom row.
pub struct Sprite {
    pub bgr: Mat,
    pub alpha: Mat,
    /// Horizontal position of the feet as a fraction of the width (0 = left edge).
    pub anchor_x: f32,
}

/// A person followed over consecutive frames: a walk cycle, walking to the right.
pub struct SpriteTrack {
    pub frames: Vec<Sprite>,
    /// [px] median height of the person in the source video.
    pub height_px: f32,
}

/// The people cut out of the video, longest track first.
pub struct SpriteSet {
    pub tracks: Vec<SpriteTrack>,
}

/// Frames sampled for the background median.
const BACKGROUND_SAMPLES: usize = 41;
/// Frames scanned for people.
const SCAN_FRAMES: usize = 400;
/// At most this many tracks are kept, each of at most this many frames.
const MAX_TRACKS: usize = 4;
const MAX_TRACK_FRAMES: usize = 40;
/// A track needs this many frames to be a walk cycle.
const MIN_TRACK_FRAMES: usize = 12;
/// Colour distance (max over channels) from the background that counts as foreground.
const FOREGROUND_THRESHOLD: u8 = 28;

struct Candidate {
    rect: Rect,
    label: i32,
}

struct Building {
    rects: Vec<Rect>,
    sprites: Vec<Sprite>,
    last_frame: usize,
}

/// Bump when the extraction changes, so that stale caches are not used.
const EXTRACTION_VERSION: u32 = 1;

impl SpriteSet {
    /// The sprites of `video`: from the cache when it holds them, else extracted (and cached;
    /// a cache that cannot be written is logged and skipped).
    pub fn load_or_extract(video: &Path) -> Result<Self, SourceError> {
        let dir = cache_dir(video);
        if let Some(dir) = &dir {
            match Self::load(dir) {
                Ok(Some(set)) => return Ok(set),
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!(cache = %dir.display(), "sprite cache unreadable, extracting again: {e}")
                }
            }
        }
        let set = Self::extract(video)?;
        if let Some(dir) = &dir {
            if let Err(e) = set.save(dir) {
                tracing::warn!(cache = %dir.display(), "cannot cache the sprites: {e}");
            }
        }
        Ok(set)
    }

    /// Writes every sprite as `t<track>_<frame>.png` (BGRA) and `index.txt` (one line per
    /// sprite: track, frame, anchor_x, the track's height_px), the index last so that a partial
    /// cache is never read.
    pub fn save(&self, dir: &Path) -> Result<(), String> {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
        let mut index = String::new();
        for (t, track) in self.tracks.iter().enumerate() {
            for (f, s) in track.frames.iter().enumerate() {
                let mut channels = Vector::<Mat>::new();
                core::split(&s.bgr, &mut channels).map_err(|e| e.to_string())?;
                channels.push(s.alpha.clone());
                let mut bgra = Mat::default();
                core::merge(&channels, &mut bgra).map_err(|e| e.to_string())?;
                let path = dir.join(format!("t{t}_{f}.png"));
                opencv::imgcodecs::imwrite_def(&path, &bgra).map_err(|e| e.to_string())?;
                index.push_str(&format!("{t} {f} {} {}\n", s.anchor_x, track.height_px));
            }
        }
        std::fs::write(dir.join("index.txt"), index).map_err(|e| e.to_string())
    }

    /// The cached set, `None` when there is no complete cache.
    pub fn load(dir: &Path) -> Result<Option<Self>, String> {
        let Ok(index) = std::fs::read_to_string(dir.join("index.txt")) else {
            return Ok(None);
        };
        let mut tracks: Vec<SpriteTrack> = Vec::new();
        for line in index.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            let [t, i, anchor, height] = f[..] else {
                return Err(format!("bad index line '{line}'"));
            };
            let num = |s: &str| s.parse::<f32>().map_err(|e| format!("'{line}': {e}"));
            let (t, anchor_x, height_px) = (num(t)? as usize, num(anchor)?, num(height)?);
            let path = dir.join(format!("t{t}_{i}.png"));
            let bgra = opencv::imgcodecs::imread(&path, opencv::imgcodecs::IMREAD_UNCHANGED)
                .map_err(|e| e.to_string())?;
            if bgra.channels() != 4 {
                return Err(format!("{} is not a BGRA image", path.display()));
            }
            let mut channels = Vector::<Mat>::new();
            core::split(&bgra, &mut channels).map_err(|e| e.to_string())?;
            let alpha = channels.get(3).map_err(|e| e.to_string())?;
            channels.remove(3).map_err(|e| e.to_string())?;
            let mut bgr = Mat::default();
            core::merge(&channels, &mut bgr).map_err(|e| e.to_string())?;
            if tracks.len() <= t {
                tracks.resize_with(t + 1, || SpriteTrack {
                    frames: Vec::new(),
                    height_px,
                });
            }
            tracks[t].frames.push(Sprite {
                bgr,
                alpha,
                anchor_x,
            });
        }
        Ok(
            (!tracks.is_empty() && tracks.iter().all(|t| !t.frames.is_empty()))
                .then_some(Self { tracks }),
        )
    }

    /// Cuts people out of `video` (no cache); errors name the file.
    pub fn extract(video: &Path) -> Result<Self, SourceError> {
        let name = video.display().to_string();
        let err = |reason: String| SourceError::Open {
            source_name: format!("actor imagery {name}"),
            reason,
        };
        let cv = |e: opencv::Error| err(e.to_string());
        if !video.is_file() {
            return Err(err("no such file".into()));
        }
        let mut cap = VideoCapture::from_file(&name, videoio::CAP_ANY).map_err(cv)?;
        if !cap.is_opened().map_err(cv)? {
            return Err(err("OpenCV cannot decode it".into()));
        }
        let total = cap.get(videoio::CAP_PROP_FRAME_COUNT).map_err(cv)?.max(0.0) as usize;
        if total < BACKGROUND_SAMPLES {
            return Err(err(format!(
                "{total} frames is too short for a background model"
            )));
        }
        let background = median_background(&mut cap, total).map_err(cv)?;
        cap.set(videoio::CAP_PROP_POS_FRAMES, 0.0).map_err(cv)?;
        let tracks = find_tracks(&mut cap, &background, total.min(SCAN_FRAMES)).map_err(cv)?;
        if tracks.is_empty() {
            return Err(err("found no isolated walking person to cut out".into()));
        }
        Ok(Self { tracks })
    }
}

/// Where the sprites of `video` are cached, `None` if the file cannot be inspected.
fn cache_dir(video: &Path) -> Option<std::path::PathBuf> {
    let meta = std::fs::metadata(video).ok()?;
    let modified = meta
        .modified()
        .ok()?
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?
        .as_nanos();
    let key = format!(
        "{}|{}|{modified}|{EXTRACTION_VERSION}",
        video.display(),
        meta.len()
    );
    // FNV-1a: a stable name for the key.
    let hash = key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    Some(std::env::temp_dir().join(format!("cinepilot-sprites-{hash:016x}")))
}

/// The per-pixel median of frames spread evenly over the video.
fn median_background(cap: &mut VideoCapture, total: usize) -> opencv::Result<Mat> {
    let every = total / BACKGROUND_SAMPLES;
    let mut samples: Vec<Vec<u8>> = Vec::with_capacity(BACKGROUND_SAMPLES);
    let mut frame = Mat::default();
    let mut first = Mat::default();
    for i in 0..every * BACKGROUND_SAMPLES {
        if !cap.grab()? {
            break;
        }
        if i % every == 0 {
            cap.retrieve(&mut frame, 0)?;
            if first.empty() {
                first = frame.clone();
            }
            samples.push(frame.data_bytes()?.to_vec());
        }
    }
    let mut out = first.clone();
    let bytes = out.data_bytes_mut()?;
    let mut column = vec![0u8; samples.len()];
    let mid = samples.len() / 2;
    for (i, b) in bytes.iter_mut().enumerate() {
        for (c, s) in column.iter_mut().zip(&samples) {
            *c = s[i];
        }
        *b = *column.select_nth_unstable(mid).1;
    }
    Ok(out)
}

/// The foreground mask of `frame`: cleaned by an opening (specks) and a closing (holes).
fn foreground(frame: &Mat, background: &Mat, mask: &mut Mat) -> opencv::Result<()> {
    let (f, b) = (frame.data_bytes()?, background.data_bytes()?);
    let mut raw =
        Mat::new_rows_cols_with_default(frame.rows(), frame.cols(), CV_8UC1, Scalar::all(0.0))?;
    for (m, (p, q)) in raw
        .data_bytes_mut()?
        .iter_mut()
        .zip(f.chunks_exact(3).zip(b.chunks_exact(3)))
    {
        let d = p[0]
            .abs_diff(q[0])
            .max(p[1].abs_diff(q[1]))
            .max(p[2].abs_diff(q[2]));
        *m = if d > FOREGROUND_THRESHOLD { 255 } else { 0 };
    }
    let kernel = |n| {
        imgproc::get_structuring_element(
            imgproc::MORPH_ELLIPSE,
            Size::new(n, n),
            Point::new(-1, -1),
        )
    };
    let mut opened = Mat::default();
    let border = imgproc::morphology_default_border_value()?;
    imgproc::morphology_ex(
        &raw,
        &mut opened,
        imgproc::MORPH_OPEN,
        &kernel(3)?,
        Point::new(-1, -1),
        1,
        core::BORDER_CONSTANT,
        border,
    )?;
    imgproc::morphology_ex(
        &opened,
        mask,
        imgproc::MORPH_CLOSE,
        &kernel(9)?,
        Point::new(-1, -1),
        1,
        core::BORDER_CONSTANT,
        border,
    )?;
    Ok(())
}

/// Components of `mask` shaped like one upright person, standing apart from the others.
fn candidates(mask: &Mat, labels: &mut Mat) -> opencv::Result<Vec<Candidate>> {
    let mut stats = Mat::default();
    let mut centroids = Mat::default();
    let n = imgproc::connected_components_with_stats(
        mask,
        labels,
        &mut stats,
        &mut centroids,
        8,
        core::CV_32S,
    )?;
    let (w, h) = (mask.cols(), mask.rows());
    let mut boxes = Vec::new();
    for i in 1..n {
        let s = |k| stats.at_2d::<i32>(i, k).copied();
        let rect = Rect::new(
            s(imgproc::CC_STAT_LEFT)?,
            s(imgproc::CC_STAT_TOP)?,
            s(imgproc::CC_STAT_WIDTH)?,
            s(imgproc::CC_STAT_HEIGHT)?,
        );
        let area = s(imgproc::CC_STAT_AREA)?;
        if area >= 40 {
            boxes.push((i, rect, area));
        }
    }
    let mut out = Vec::new();
    for &(label, r, area) in &boxes {
        let aspect = r.height as f32 / r.width.max(1) as f32;
        let fill = area as f32 / (r.width * r.height).max(1) as f32;
        let inside = r.x > 3 && r.y > 3 && r.x + r.width < w - 3 && r.y + r.height < h - 3;
        if !(80..=260).contains(&r.height)
            || !(1.9..=4.5).contains(&aspect)
            || fill < 0.4
            || !inside
        {
            continue;
        }
        let margin = Rect::new(r.x - 10, r.y - 10, r.width + 20, r.height + 20);
        let alone = boxes
            .iter()
            .all(|&(other, o, _)| other == label || (o & margin).area() == 0);
        if alone {
            out.push(Candidate { rect: r, label });
        }
    }
    Ok(out)
}

/// The sprite of component `label` inside `rect` of `frame`.
fn cut_out(frame: &Mat, labels: &Mat, c: &Candidate) -> opencv::Result<Sprite> {
    let r = c.rect;
    let bgr = Mat::roi(frame, r)?.try_clone()?;
    let mut hard = Mat::new_rows_cols_with_default(r.height, r.width, CV_8UC1, Scalar::all(0.0))?;
    let mut feet = (0.0f32, 0.0f32);
    for y in 0..r.height {
        for x in 0..r.width {
            if *labels.at_2d::<i32>(r.y + y, r.x + x)? == c.label {
                *hard.at_2d_mut::<u8>(y, x)? = 255;
                if y >= r.height * 9 / 10 {
                    feet.0 += x as f32;
                    feet.1 += 1.0;
                }
            }
        }
    }
    let mut alpha = Mat::default();
    imgproc::gaussian_blur_def(&hard, &mut alpha, Size::new(3, 3), 0.0)?;
    let anchor_x = if feet.1 > 0.0 {
        (feet.0 / feet.1 + 0.5) / r.width as f32
    } else {
        0.5
    };
    Ok(Sprite {
        bgr,
        alpha,
        anchor_x,
    })
}

fn flip(s: &Sprite) -> opencv::Result<Sprite> {
    let (mut bgr, mut alpha) = (Mat::default(), Mat::default());
    core::flip(&s.bgr, &mut bgr, 1)?;
    core::flip(&s.alpha, &mut alpha, 1)?;
    Ok(Sprite {
        bgr,
        alpha,
        anchor_x: 1.0 - s.anchor_x,
    })
}

fn find_tracks(
    cap: &mut VideoCapture,
    background: &Mat,
    frames: usize,
) -> opencv::Result<Vec<SpriteTrack>> {
    let (mut frame, mut mask, mut labels) = (Mat::default(), Mat::default(), Mat::default());
    let mut open: Vec<Building> = Vec::new();
    let mut done: Vec<Building> = Vec::new();
    for k in 0..frames {
        if !cap.read(&mut frame)? || frame.empty() {
            break;
        }
        foreground(&frame, background, &mut mask)?;
        for c in candidates(&mask, &mut labels)? {
            let centre = |r: &Rect| {
                (
                    r.x as f32 + 0.5 * r.width as f32,
                    r.y as f32 + 0.5 * r.height as f32,
                )
            };
            let (cx, cy) = centre(&c.rect);
            let hit = open.iter_mut().find(|t| {
                let last = t.rects[t.rects.len() - 1];
                let (lx, ly) = centre(&last);
                let dist = ((cx - lx).powi(2) + (cy - ly).powi(2)).sqrt();
                t.last_frame + 1 == k
                    && dist < 0.3 * last.height as f32
                    && (c.rect.height - last.height).abs() as f32 <= 0.2 * last.height as f32
            });
            let sprite = cut_out(&frame, &labels, &c)?;
            match hit {
                Some(t) if t.sprites.len() < MAX_TRACK_FRAMES => {
                    t.rects.push(c.rect);
                    t.sprites.push(sprite);
                    t.last_frame = k;
                }
                Some(_) => {}
                None => open.push(Building {
                    rects: vec![c.rect],
                    sprites: vec![sprite],
                    last_frame: k,
                }),
            }
        }
        let (ended, still): (Vec<_>, Vec<_>) = open.into_iter().partition(|t| t.last_frame + 1 < k);
        done.extend(ended);
        open = still;
    }
    done.extend(open);
    done.retain(|t| t.sprites.len() >= MIN_TRACK_FRAMES);
    done.sort_by_key(|t| std::cmp::Reverse(t.sprites.len() * t.rects[0].height as usize));
    done.truncate(MAX_TRACKS);
    done.into_iter()
        .map(|t| {
            let first = t.rects[0];
            let last = t.rects[t.rects.len() - 1];
            let walks_left = last.x + last.width / 2 < first.x + first.width / 2;
            let mut heights: Vec<i32> = t.rects.iter().map(|r| r.height).collect();
            heights.sort_unstable();
            let frames = if walks_left {
                t.sprites
                    .iter()
                    .map(flip)
                    .collect::<opencv::Result<Vec<_>>>()?
            } else {
                t.sprites
            };
            Ok(SpriteTrack {
                frames,
                height_px: heights[heights.len() / 2] as f32,
            })
        })
        .collect()
}
