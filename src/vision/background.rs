//! The background of each view: the mean (or the median) of the frames
//! before the LED switches on, when no wire is out yet. Every later frame is
//! divided by it, which leaves the fraction of light the wire stops, with
//! the uneven lighting and the static clutter (nozzle, tank edge, dust)
//! gone. It is kept with its reciprocal, since a frame is divided by it
//! pixel by pixel and a multiply costs a fraction of a divide.

use super::gain::gain_sample;
use super::ViewSpec;
use crate::recording::format::{Roi, View};
use crate::recording::{Frame, Grey, Samples};

/// Crop a view's ROI out of a frame, as grey levels on the 8-bit scale.
pub fn crop(frame: &Frame, view: &View) -> Vec<f32> {
    let mut out = Vec::with_capacity(view.roi.area());
    for span in view.roi.row_spans(frame.width) {
        frame.extend_grey(span.start, span.len(), &mut out);
    }
    out
}

/// How the wire-free frames are combined into the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundMethod {
    /// Their mean: the least noise.
    #[default]
    Mean,
    /// Each pixel's median over the last [`MEDIAN_FRAMES`] of them: robust
    /// to something passing through a few of them (a bubble, a hand).
    Median,
}

/// The median background keeps at most this many frames (bounded memory).
pub const MEDIAN_FRAMES: usize = 31;

/// A background per view, accumulated frame by frame.
#[derive(Debug, Clone)]
pub struct BackgroundSum {
    method: BackgroundMethod,
    /// Mean only: per view, the sums of each pixel over the frames added.
    sums: Vec<Sums>,
    /// Each view's ROI.
    rois: Vec<Roi>,
    /// Median only: the last frames' crops, per frame per view.
    kept: std::collections::VecDeque<Vec<Vec<f32>>>,
    count: usize,
    /// One count of the frames added (grey levels): the background's floor.
    lsb: f32,
}

/// One view's sums of its pixels over the frames added.
#[derive(Debug, Clone)]
enum Sums {
    /// Of 8-bit samples, exact (255 times 16 million frames fit): half
    /// the memory of `f64` sums, which every frame is added to in turn and
    /// which were evicted from the cache between frames.
    Eight(Vec<u32>),
    /// Of grey levels (a 16-bit frame has come).
    Grey(Vec<f64>),
}

impl BackgroundSum {
    /// A mean background.
    pub fn new(views: &[ViewSpec]) -> Self {
        Self::with_method(views, BackgroundMethod::Mean)
    }
    /// An empty sum for `views`, combined by `method`.
    pub fn with_method(views: &[ViewSpec], method: BackgroundMethod) -> Self {
        let rois: Vec<Roi> = views.iter().map(|v| v.view.roi).collect();
        Self {
            method,
            sums: rois
                .iter()
                .map(|r| Sums::Eight(vec![0; r.area()]))
                .collect(),
            rois,
            kept: std::collections::VecDeque::new(),
            count: 0,
            lsb: <u8 as Grey>::LSB,
        }
    }
    /// Add a frame known to hold no wire.
    pub fn add(&mut self, frame: &Frame, views: &[ViewSpec]) {
        if let Samples::Sixteen(_) = frame.samples {
            self.lsb = self.lsb.min(<u16 as Grey>::LSB);
        }
        match self.method {
            BackgroundMethod::Mean => {
                for (sum, v) in self.sums.iter_mut().zip(views) {
                    sum.add(frame, v.view.roi);
                }
            }
            BackgroundMethod::Median => {
                if self.kept.len() == MEDIAN_FRAMES {
                    self.kept.pop_front();
                }
                self.kept
                    .push_back(views.iter().map(|v| crop(frame, &v.view)).collect());
            }
        }
        self.count += 1;
    }
    /// Frames added so far.
    pub fn count(&self) -> usize {
        self.count
    }
    /// The background, per view, floored at one count of the frames (a
    /// pixel black in every frame would divide by zero).
    pub fn background(&self) -> Vec<Background> {
        let means: Vec<Vec<f32>> = match self.method {
            BackgroundMethod::Mean => {
                let n = self.count.max(1) as f64;
                self.sums
                    .iter()
                    .map(|s| match s {
                        Sums::Eight(s) => s.iter().map(|&v| (f64::from(v) / n) as f32).collect(),
                        Sums::Grey(s) => s.iter().map(|v| (v / n) as f32).collect(),
                    })
                    .collect()
            }
            BackgroundMethod::Median => (0..self.rois.len())
                .map(|view| {
                    let mut column = Vec::with_capacity(self.kept.len());
                    (0..self.rois[view].area())
                        .map(|i| {
                            column.clear();
                            column.extend(self.kept.iter().map(|f| f[view][i]));
                            crate::stats::median_by(&mut column, f32::total_cmp).unwrap_or(0.0)
                        })
                        .collect()
                })
                .collect(),
        };
        means
            .into_iter()
            .zip(&self.rois)
            .map(|(m, roi)| {
                let grey: Vec<f32> = m.into_iter().map(|v| v.max(self.lsb)).collect();
                let inverse: Vec<f32> = grey.iter().map(|g| 1.0 / g).collect();
                let (w, h) = (roi.width as usize, roi.height as usize);
                let mut gain_inverse = Vec::new();
                gain_sample(w, h, |r, c| gain_inverse.push(inverse[r * w + c]));
                Background {
                    grey,
                    inverse,
                    gain_inverse,
                }
            })
            .collect()
    }
}

impl Sums {
    /// Add the ROI `roi` of `frame`.
    fn add(&mut self, frame: &Frame, roi: Roi) {
        fn rows<T: Grey, S>(
            samples: &[T],
            width: u32,
            roi: Roi,
            sums: &mut [S],
            add: impl Fn(&mut S, T),
        ) {
            let w = roi.width as usize;
            for (span, sums) in roi.row_spans(width).zip(sums.chunks_exact_mut(w.max(1))) {
                for (s, &p) in sums.iter_mut().zip(&samples[span]) {
                    add(s, p);
                }
            }
        }
        let width = frame.width;
        match &frame.samples {
            Samples::Eight(p) => match self {
                Sums::Eight(sums) => rows(p, width, roi, sums, |s, p| *s += u32::from(p)),
                Sums::Grey(sums) => rows(p, width, roi, sums, |s, p| *s += f64::from(p.grey())),
            },
            Samples::Sixteen(p) => {
                if let Sums::Eight(sums) = self {
                    *self = Sums::Grey(sums.iter().map(|&v| f64::from(v)).collect());
                }
                if let Sums::Grey(sums) = self {
                    rows(p, width, roi, sums, |s, p| *s += f64::from(p.grey()));
                }
            }
        }
    }
}

/// One view's background: the mean (or median) of its wire-free frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// Per pixel of the ROI, row-major (grey levels, at least 1).
    pub grey: Vec<f32>,
    /// Its reciprocal (1 / grey level): every frame is divided by the
    /// background, and a multiply costs a fraction of a divide.
    pub inverse: Vec<f32>,
    /// The reciprocal at the pixels of [`gain_sample`], in its order: the
    /// frame's gain is measured there before anything else of the view is
    /// read, and gathering these from `inverse` read a third of its
    /// memory.
    pub gain_inverse: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_background_ignores_what_passes_through_a_few_frames() {
        let view = View {
            name: "front".into(),
            roi: [0, 0, 4, 3].into(),
            nozzle_px: [2.0, 0.0],
            mm_per_px: 1.0,
            mirrored: false,
        };
        let specs = [ViewSpec::new(&view, [100, 100, 2, 2].into())];
        let frame = |level: u8, blob: bool| {
            Frame::eight(
                4,
                3,
                (0..12)
                    .map(|i| if blob && i == 5 { 20 } else { level + i })
                    .collect(),
            )
        };
        let (mut mean, mut median) = (
            BackgroundSum::new(&specs),
            BackgroundSum::with_method(&specs, BackgroundMethod::Median),
        );
        // Five frames at 100 + i grey levels; a dark blob on pixel 5 in one.
        for blob in [false, false, true, false, false] {
            mean.add(&frame(100, blob), &specs);
            median.add(&frame(100, blob), &specs);
        }
        let (mean, median) = (&mean.background()[0], &median.background()[0]);
        assert_eq!(median.grey[5], 105.0);
        assert_eq!(median.grey[0], 100.0);
        assert!((mean.grey[5] - (4.0 * 105.0 + 20.0) / 5.0).abs() < 1e-4);
        assert!((median.inverse[5] - 1.0 / 105.0).abs() < 1e-9);
    }
}
