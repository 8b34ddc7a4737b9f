//! `[[capture.v4l2]]`: one entry per camera (in `[[cameras]]` order) with its device, the
//! preferred pixel format and the UVC controls that matter for measurement.
//!
//! Why the controls: a camera's intrinsics (fx, fy, cx, cy, distortion) are calibrated at
//! one focus setting, and auto-focus moves the lens, so they stop being true (issue 7).
//! Auto exposure and auto white balance change brightness and colour from frame to frame,
//! which moves the HSV detector's thresholds and the boxes of a learned detector. The keys
//! map to the standard V4L2 camera controls (Linux `v4l2-controls.h`):
//!
//! | key | control | meaning |
//! |---|---|---|
//! | `focus_auto` | `V4L2_CID_FOCUS_AUTO` | continuous auto-focus on/off |
//! | `focus_absolute` | `V4L2_CID_FOCUS_ABSOLUTE` | lens position, device units |
//! | `exposure_auto` | `V4L2_CID_EXPOSURE_AUTO` | `manual` (1), `auto` (0), `shutter_priority` (2), `aperture_priority` (3) |
//! | `exposure_absolute` | `V4L2_CID_EXPOSURE_ABSOLUTE` | exposure time, units of 100 µs |
//! | `white_balance_auto` | `V4L2_CID_AUTO_WHITE_BALANCE` | auto white balance on/off |
//! | `white_balance_temperature` | `V4L2_CID_WHITE_BALANCE_TEMPERATURE` | K |
//! | `gain` | `V4L2_CID_GAIN` | device units |
//! | `power_line_frequency` | `V4L2_CID_POWER_LINE_FREQUENCY` | `disabled` (0), `50hz` (1), `60hz` (2), `auto` (3) |
//!
//! Lamps on 50 Hz mains flicker at 100 Hz (60 Hz mains: 120 Hz). A manual exposure that is
//! not a whole number of flicker periods — 10 ms, or 8.33 ms under 60 Hz — integrates a
//! varying share of a period and the image brightness beats from frame to frame; the
//! power-line setting makes the camera's own exposure logic avoid it. `graspd doctor`
//! warns about a manual exposure that is not such a multiple.
//!
//! A key left out leaves that control as the camera has it. A control the camera does not
//! have is a warning, unless its key is listed in `required_controls`: then opening the
//! camera fails (use it for the focus on a calibrated camera).
//!
//! The old form `capture.devices = ["/dev/video0", ...]` still works (no controls set);
//! giving both `devices` and `[[capture.v4l2]]` is refused with a message.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::problem::ConfigProblem;

/// The pixel format asked of the camera first; the other one is the fallback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum V4l2PixelFormat {
    /// Motion-JPEG (`MJPG`): full frame rate at large sizes over USB 2.
    #[default]
    Mjpeg,
    /// YUV 4:2:2 (`YUYV`): uncompressed, limited to small sizes at 30 FPS over USB 2.
    Yuyv,
}

impl V4l2PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            V4l2PixelFormat::Mjpeg => *b"MJPG",
            V4l2PixelFormat::Yuyv => *b"YUYV",
        }
    }

    /// The other format (the fallback).
    pub fn other(self) -> Self {
        match self {
            V4l2PixelFormat::Mjpeg => V4l2PixelFormat::Yuyv,
            V4l2PixelFormat::Yuyv => V4l2PixelFormat::Mjpeg,
        }
    }

    /// The format with this four-character code, if it is one of the two.
    pub fn from_fourcc(code: [u8; 4]) -> Option<Self> {
        match &code {
            b"MJPG" => Some(V4l2PixelFormat::Mjpeg),
            b"YUYV" => Some(V4l2PixelFormat::Yuyv),
            _ => None,
        }
    }
}

/// `V4L2_CID_EXPOSURE_AUTO`'s menu (`enum v4l2_exposure_auto_type`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExposureMode {
    /// `V4L2_EXPOSURE_AUTO` (0): automatic exposure time and iris.
    Auto,
    /// `V4L2_EXPOSURE_MANUAL` (1): `exposure_absolute` is used.
    Manual,
    /// `V4L2_EXPOSURE_SHUTTER_PRIORITY` (2): manual exposure time, automatic iris.
    ShutterPriority,
    /// `V4L2_EXPOSURE_APERTURE_PRIORITY` (3): automatic exposure time (what UVC webcams
    /// call "auto").
    AperturePriority,
}

impl ExposureMode {
    /// The menu value.
    pub fn menu_value(self) -> i64 {
        match self {
            ExposureMode::Auto => 0,
            ExposureMode::Manual => 1,
            ExposureMode::ShutterPriority => 2,
            ExposureMode::AperturePriority => 3,
        }
    }

    /// Whether `exposure_absolute` takes effect in this mode.
    pub fn uses_exposure_time(self) -> bool {
        matches!(self, ExposureMode::Manual | ExposureMode::ShutterPriority)
    }
}

/// `V4L2_CID_POWER_LINE_FREQUENCY`'s menu (`enum v4l2_power_line_frequency`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PowerLineFrequency {
    /// `V4L2_CID_POWER_LINE_FREQUENCY_DISABLED` (0).
    #[serde(rename = "disabled")]
    Disabled,
    /// `V4L2_CID_POWER_LINE_FREQUENCY_50HZ` (1).
    #[serde(rename = "50hz")]
    Hz50,
    /// `V4L2_CID_POWER_LINE_FREQUENCY_60HZ` (2).
    #[serde(rename = "60hz")]
    Hz60,
    /// `V4L2_CID_POWER_LINE_FREQUENCY_AUTO` (3).
    #[serde(rename = "auto")]
    Auto,
}

impl PowerLineFrequency {
    /// The menu value.
    pub fn menu_value(self) -> i64 {
        match self {
            PowerLineFrequency::Disabled => 0,
            PowerLineFrequency::Hz50 => 1,
            PowerLineFrequency::Hz60 => 2,
            PowerLineFrequency::Auto => 3,
        }
    }

    /// The flicker period of lamps on this mains frequency, in the 100 µs units of
    /// `exposure_absolute` (half the mains period); `None` when unknown.
    pub fn flicker_period_100us(self) -> Option<f64> {
        match self {
            PowerLineFrequency::Hz50 => Some(100.0),
            PowerLineFrequency::Hz60 => Some(10_000.0 / 120.0),
            PowerLineFrequency::Disabled | PowerLineFrequency::Auto => None,
        }
    }
}

/// Whether a manual exposure (100 µs units) is a whole number of flicker periods of
/// `mains` light, within one unit (the control's resolution); `None` when the mains
/// frequency is not known.
pub fn exposure_avoids_flicker(exposure_100us: i64, mains: PowerLineFrequency) -> Option<bool> {
    let period = mains.flicker_period_100us()?;
    let n = (exposure_100us as f64 / period).round().max(1.0);
    Some((exposure_100us as f64 - n * period).abs() <= 1.0)
}

/// One `[[capture.v4l2]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct V4l2CameraConfig {
    /// The device, e.g. `/dev/v4l/by-id/usb-046d_HD_Pro_Webcam_C920_XXXX-video-index0`.
    pub device: PathBuf,
    /// `mjpeg` (default) or `yuyv`; the other is tried when the camera refuses this one.
    #[serde(default)]
    pub pixel_format: V4l2PixelFormat,
    /// Continuous auto-focus (false for a calibrated camera).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_auto: Option<bool>,
    /// Fixed lens position (device units; C920: 0–250 in steps of 5, 0 = infinity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_absolute: Option<i64>,
    /// Exposure mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure_auto: Option<ExposureMode>,
    /// Exposure time (units of 100 µs; 30 FPS allows at most 333).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure_absolute: Option<i64>,
    /// Auto white balance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub white_balance_auto: Option<bool>,
    /// White balance temperature (K).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub white_balance_temperature: Option<i64>,
    /// Analogue gain (device units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<i64>,
    /// Mains frequency of the lab's lighting, for the camera's anti-flicker logic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power_line_frequency: Option<PowerLineFrequency>,
    /// Keys of controls that must exist and take their value, else the camera does not
    /// open (e.g. `["focus_auto", "focus_absolute"]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub required_controls: Vec<String>,
}

impl V4l2CameraConfig {
    /// The device with the default format and no controls (the old `capture.devices`).
    pub fn for_device(device: PathBuf) -> Self {
        V4l2CameraConfig {
            device,
            pixel_format: V4l2PixelFormat::Mjpeg,
            focus_auto: None,
            focus_absolute: None,
            exposure_auto: None,
            exposure_absolute: None,
            white_balance_auto: None,
            white_balance_temperature: None,
            gain: None,
            power_line_frequency: None,
            required_controls: Vec::new(),
        }
    }

    /// Whether any control is configured.
    pub fn sets_any_control(&self) -> bool {
        self.focus_auto.is_some()
            || self.focus_absolute.is_some()
            || self.exposure_auto.is_some()
            || self.exposure_absolute.is_some()
            || self.white_balance_auto.is_some()
            || self.white_balance_temperature.is_some()
            || self.gain.is_some()
            || self.power_line_frequency.is_some()
    }
}

/// Config keys of the controls, in the order they are set.
pub const CONTROL_KEYS: [&str; 8] = [
    "power_line_frequency",
    "focus_auto",
    "focus_absolute",
    "exposure_auto",
    "exposure_absolute",
    "white_balance_auto",
    "white_balance_temperature",
    "gain",
];

/// Checks the entries (and, for `backend = "v4l2"`, that there is one per camera):
/// returns the first problem (dotted key and message).
pub fn validate(
    entries: &[V4l2CameraConfig],
    devices: &[PathBuf],
    cameras: usize,
    is_backend: bool,
) -> Result<(), ConfigProblem> {
    let bad = |k: String, m: String| Err(ConfigProblem::new(k, m));
    if !entries.is_empty() && !devices.is_empty() {
        return bad(
            "capture.devices".into(),
            "is given together with [[capture.v4l2]] entries; move each device into its \
             [[capture.v4l2]] entry (`device = ...`) and remove capture.devices"
                .into(),
        );
    }
    if is_backend {
        let (key, n) = if entries.is_empty() {
            ("capture.devices", devices.len())
        } else {
            ("capture.v4l2", entries.len())
        };
        if n != cameras {
            return bad(
                key.into(),
                format!(
                    "has {n} entries; give one per [[cameras]] entry ({cameras}), in the same \
                     order ([[capture.v4l2]] with `device = \"/dev/v4l/by-id/...\"`)"
                ),
            );
        }
    }
    for (i, d) in devices.iter().enumerate() {
        if d.as_os_str().is_empty() {
            return bad(
                format!("capture.devices[{i}]"),
                "is empty; give the device path, e.g. \"/dev/video0\"".into(),
            );
        }
    }
    for (i, e) in entries.iter().enumerate() {
        let key = |k: &str| format!("capture.v4l2[{i}].{k}");
        if e.device.as_os_str().is_empty() {
            return bad(
                key("device"),
                "is empty; give the device path (see `v4l2-ctl --list-devices`)".into(),
            );
        }
        let ranges = [
            ("focus_absolute", e.focus_absolute, 0, 1_000_000),
            ("exposure_absolute", e.exposure_absolute, 1, 1_000_000),
            (
                "white_balance_temperature",
                e.white_balance_temperature,
                1000,
                20_000,
            ),
            ("gain", e.gain, 0, 1_000_000),
        ];
        for (k, v, lo, hi) in ranges {
            if let Some(v) = v
                && !(lo..=hi).contains(&v)
            {
                return bad(key(k), format!("is {v}; allowed: {lo} to {hi}"));
            }
        }
        if e.focus_auto == Some(true) && e.focus_absolute.is_some() {
            return bad(
                key("focus_absolute"),
                "has no effect while focus_auto = true; set focus_auto = false for a fixed focus"
                    .into(),
            );
        }
        if let (Some(mode), Some(_)) = (e.exposure_auto, e.exposure_absolute)
            && !mode.uses_exposure_time()
        {
            return bad(
                key("exposure_absolute"),
                format!(
                    "has no effect with exposure_auto = \"{}\"; use \"manual\"",
                    serde_plain_name(mode)
                ),
            );
        }
        if e.white_balance_auto == Some(true) && e.white_balance_temperature.is_some() {
            return bad(
                key("white_balance_temperature"),
                "has no effect while white_balance_auto = true; set white_balance_auto = false"
                    .into(),
            );
        }
        for (j, name) in e.required_controls.iter().enumerate() {
            let k = format!("capture.v4l2[{i}].required_controls[{j}]");
            if !CONTROL_KEYS.contains(&name.as_str()) {
                return bad(
                    k,
                    format!(
                        "`{name}` is not a control key; allowed: {}",
                        CONTROL_KEYS.join(", ")
                    ),
                );
            }
            let set = match name.as_str() {
                "focus_auto" => e.focus_auto.is_some(),
                "focus_absolute" => e.focus_absolute.is_some(),
                "exposure_auto" => e.exposure_auto.is_some(),
                "exposure_absolute" => e.exposure_absolute.is_some(),
                "white_balance_auto" => e.white_balance_auto.is_some(),
                "white_balance_temperature" => e.white_balance_temperature.is_some(),
                "power_line_frequency" => e.power_line_frequency.is_some(),
                _ => e.gain.is_some(),
            };
            if !set {
                return bad(
                    k,
                    format!("`{name}` is required but has no value; set capture.v4l2[{i}].{name}"),
                );
            }
        }
    }
    Ok(())
}

/// The config spelling of an exposure mode.
fn serde_plain_name(mode: ExposureMode) -> &'static str {
    match mode {
        ExposureMode::Auto => "auto",
        ExposureMode::Manual => "manual",
        ExposureMode::ShutterPriority => "shutter_priority",
        ExposureMode::AperturePriority => "aperture_priority",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry() -> V4l2CameraConfig {
        V4l2CameraConfig {
            focus_auto: Some(false),
            focus_absolute: Some(0),
            exposure_auto: Some(ExposureMode::Manual),
            exposure_absolute: Some(150),
            white_balance_auto: Some(false),
            white_balance_temperature: Some(4000),
            gain: None,
            required_controls: vec!["focus_auto".into()],
            ..V4l2CameraConfig::for_device("/dev/video0".into())
        }
    }

    #[test]
    fn exposures_that_avoid_flicker_are_whole_flicker_periods() {
        use PowerLineFrequency::*;
        // 50 Hz mains: lamps flicker at 100 Hz, 10 ms = 100 units.
        assert_eq!(exposure_avoids_flicker(100, Hz50), Some(true));
        assert_eq!(exposure_avoids_flicker(200, Hz50), Some(true));
        // The old lab value, 15.6 ms, beats against 10 ms.
        assert_eq!(exposure_avoids_flicker(156, Hz50), Some(false));
        // 60 Hz: 8.33 ms = 83.3 units; 83 and 167 are within the control's resolution.
        assert_eq!(exposure_avoids_flicker(83, Hz60), Some(true));
        assert_eq!(exposure_avoids_flicker(167, Hz60), Some(true));
        assert_eq!(exposure_avoids_flicker(100, Hz60), Some(false));
        // Shorter than one period is never a whole number of periods.
        assert_eq!(exposure_avoids_flicker(30, Hz50), Some(false));
        assert_eq!(exposure_avoids_flicker(156, Auto), None);
        let e: V4l2CameraConfig =
            toml::from_str("device = \"/dev/video0\"\npower_line_frequency = \"50hz\"\n")
                .expect("parses");
        assert_eq!(e.power_line_frequency, Some(Hz50));
        assert!(
            toml::from_str::<V4l2CameraConfig>(
                "device = \"/dev/video0\"\npower_line_frequency = \"50\"\n"
            )
            .is_err()
        );
    }

    #[test]
    fn accepts_good_entries_and_the_old_device_list() {
        assert_eq!(validate(&[entry(), entry()], &[], 2, true), Ok(()));
        assert_eq!(
            validate(&[], &["/dev/video0".into(), "/dev/video2".into()], 2, true),
            Ok(())
        );
        // Another backend: the count does not matter.
        assert_eq!(validate(&[entry()], &[], 2, false), Ok(()));
    }

    #[test]
    fn names_the_key_of_each_problem() {
        let key = |entries: &[V4l2CameraConfig], devices: &[PathBuf], n| {
            validate(entries, devices, n, true)
                .expect_err("refused")
                .key
        };
        assert_eq!(
            key(&[entry()], &["/dev/video0".into()], 1),
            "capture.devices"
        );
        assert_eq!(key(&[entry()], &[], 2), "capture.v4l2");
        assert_eq!(key(&[], &["/dev/video0".into()], 2), "capture.devices");
        let mut e = entry();
        e.white_balance_temperature = Some(100);
        assert_eq!(
            key(&[entry(), e], &[], 2),
            "capture.v4l2[1].white_balance_temperature"
        );
        let mut e = entry();
        e.focus_auto = Some(true);
        assert_eq!(key(&[e], &[], 1), "capture.v4l2[0].focus_absolute");
        let mut e = entry();
        e.exposure_auto = Some(ExposureMode::AperturePriority);
        let ConfigProblem { key: k, message: m } =
            validate(&[e], &[], 1, true).expect_err("refused");
        assert_eq!(k, "capture.v4l2[0].exposure_absolute");
        assert!(m.contains("aperture_priority"), "{m}");
        let mut e = entry();
        e.required_controls = vec!["focus_auto".into(), "zoom".into()];
        assert_eq!(key(&[e], &[], 1), "capture.v4l2[0].required_controls[1]");
        let mut e = entry();
        e.required_controls = vec!["gain".into()];
        let ConfigProblem { key: k, message: m } =
            validate(&[e], &[], 1, true).expect_err("refused");
        assert_eq!(k, "capture.v4l2[0].required_controls[0]");
        assert!(m.contains("no value"), "{m}");
        let e = V4l2CameraConfig::for_device(PathBuf::new());
        assert_eq!(key(&[e], &[], 1), "capture.v4l2[0].device");
    }

    #[test]
    fn formats_and_menu_values() {
        assert_eq!(V4l2PixelFormat::Mjpeg.other(), V4l2PixelFormat::Yuyv);
        assert_eq!(
            V4l2PixelFormat::from_fourcc(*b"YUYV"),
            Some(V4l2PixelFormat::Yuyv)
        );
        assert_eq!(V4l2PixelFormat::from_fourcc(*b"H264"), None);
        assert_eq!(ExposureMode::Manual.menu_value(), 1);
        assert_eq!(ExposureMode::AperturePriority.menu_value(), 3);
    }
}
