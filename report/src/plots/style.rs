//! The plots' look: colours, fonts and sizes, and the line styles (solid, dashed, dotted).

use plotters::prelude::*;

pub(super) const J1: RGBColor = RGBColor(31, 119, 180);
pub(super) const J2: RGBColor = RGBColor(214, 39, 40);
pub(super) const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub(super) const PURPLE: RGBColor = RGBColor(148, 103, 189);
pub(super) const GREEN_D: RGBColor = RGBColor(44, 160, 44);
pub(super) const GREY: RGBColor = RGBColor(110, 110, 110);
pub(super) const FONT: &str = "sans-serif";
pub(super) const TITLE_PX: u32 = 30;
pub(super) const CAPTION_PX: u32 = 22;
pub(super) const AXIS_DESC_PX: u32 = 20;
pub(super) const LABEL_PX: u32 = 18;
pub(super) const LEGEND_W: u32 = 270;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Dash {
    Solid,
    Dashed,
    Dotted,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct LineStyle {
    pub(super) color: RGBColor,
    width: u32,
    pub(super) dash: Dash,
}

impl LineStyle {
    pub(super) fn new(color: RGBColor, width: u32, dash: Dash) -> Self {
        Self { color, width, dash }
    }
    pub(super) fn shape(&self) -> ShapeStyle {
        self.color.stroke_width(self.width)
    }
    pub(super) fn dash_pattern(&self) -> (u32, u32) {
        match self.dash {
            Dash::Solid => (1, 0),
            Dash::Dashed => (12, 7),
            Dash::Dotted => (4, 5),
        }
    }
}

pub(super) fn solid(c: RGBColor, w: u32) -> LineStyle {
    LineStyle::new(c, w, Dash::Solid)
}

pub(super) fn dashed(c: RGBColor, w: u32) -> LineStyle {
    LineStyle::new(c, w, Dash::Dashed)
}
