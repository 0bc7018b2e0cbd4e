//! The site file's TOML form and its conversion into a [`Site`]: the raw serde structures,
//! then per camera the checks of `validate`, the floor mask and the calibration file.

use std::path::{Path, PathBuf};

use freespace_core::camera::{Camera, CameraParams};
use freespace_core::map::Grid;
use serde::Deserialize;

use super::floor_mask::{read_mask_image, FloorMask};
use super::validate::{self, camera_field, Bad};
use super::{Site, SiteCamera, SiteError};
use crate::setup::camera_file;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSite {
    name: String,
    grid: Grid,
    #[serde(default)]
    camera: Vec<RawCamera>,
    #[serde(default)]
    zone: Vec<RawZone>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawZone {
    name: String,
    // Corners as lists so that `[x, y, z]` is reported rather than silently truncated.
    polygon: Vec<Vec<f64>>,
    min_area_m2: Option<f64>,
    off_delay_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    calibration: PathBuf,
    width: u32,
    height: u32,
    // Wide so that an out-of-range value gets our message rather than serde's.
    threshold: Option<i64>,
    // Points as lists so that `[x, y, z]` is reported rather than silently truncated.
    mask: Option<Vec<Vec<Vec<f64>>>>,
    mask_image: Option<PathBuf>,
    device: Option<PathBuf>,
}

impl Site {
    /// Parses and validates site text. `path` is the site file's path: it names the file in
    /// errors and its directory resolves relative calibration and mask image paths.
    pub fn parse(text: &str, path: &Path) -> Result<Site, SiteError> {
        let raw: RawSite = toml::from_str(text).map_err(|e| SiteError::Toml {
            file: path.to_path_buf(),
            message: camera_file::toml_error_line(text, &e),
        })?;
        validate::grid(&raw.grid).map_err(|b| b.at(path))?;
        validate::camera_count(raw.camera.len()).map_err(|b| b.at(path))?;
        crate::setup::limits::check_pixels(
            raw.camera
                .iter()
                .map(|c| (c.name.as_str(), c.width, c.height)),
        )
        .map_err(|source| SiteError::Limit {
            file: path.to_path_buf(),
            source,
        })?;
        let mut cameras: Vec<SiteCamera> = Vec::with_capacity(raw.camera.len());
        for (index, cam) in raw.camera.into_iter().enumerate() {
            let cam = camera(cam, index, &cameras, path)?;
            cameras.push(cam);
        }
        let mut zones = Vec::with_capacity(raw.zone.len());
        for z in raw.zone {
            let z = super::zone::zone(z.name, z.polygon, z.min_area_m2, z.off_delay_s, &zones)
                .map_err(|b| b.at(path))?;
            zones.push(z);
        }
        Ok(Site {
            name: raw.name,
            path: path.to_path_buf(),
            grid: raw.grid,
            cameras,
            zones,
        })
    }
}

/// Camera `index` of the site file `path`, checked against the `earlier` ones.
fn camera(
    cam: RawCamera,
    index: usize,
    earlier: &[SiteCamera],
    path: &Path,
) -> Result<SiteCamera, SiteError> {
    let bad = |b: Bad| b.at(path);
    validate::camera_name(&cam.name, index, earlier).map_err(bad)?;
    validate::image_size(&cam.name, cam.width, cam.height).map_err(bad)?;
    let threshold = validate::threshold(&cam.name, cam.threshold).map_err(bad)?;
    let mask = mask(&cam, path)?;
    let (params, camera) = calibration(&cam, path)?;
    Ok(SiteCamera {
        name: cam.name,
        params,
        camera,
        width: cam.width,
        height: cam.height,
        threshold,
        mask,
        device: cam.device,
    })
}

/// The directory relative paths of the site file `path` start from.
fn base(path: &Path) -> &Path {
    path.parent().unwrap_or_else(|| Path::new(""))
}

/// The camera's floor mask: every pixel, its polygons, or its mask image (of the camera's size).
fn mask(cam: &RawCamera, path: &Path) -> Result<FloorMask, SiteError> {
    match (&cam.mask, &cam.mask_image) {
        (Some(_), Some(_)) => Err(Bad {
            field: camera_field(&cam.name, "mask, mask_image"),
            reason: "give one or the other, not both".into(),
        }
        .at(path)),
        (None, None) => Ok(FloorMask::All),
        (Some(polygons), None) => validate::polygons(&cam.name, polygons)
            .map(FloorMask::Polygons)
            .map_err(|b| b.at(path)),
        (None, Some(image)) => {
            let image_path = base(path).join(image);
            let (w, h, floor) =
                read_mask_image(&image_path).map_err(|source| SiteError::MaskImage {
                    file: path.to_path_buf(),
                    camera: cam.name.clone(),
                    image: image_path.clone(),
                    source: Box::new(source),
                })?;
            if (w, h) != (cam.width, cam.height) {
                return Err(Bad {
                    field: camera_field(&cam.name, "mask_image"),
                    reason: format!(
                        "{} is {w}x{h} pixels, expected the camera's {}x{}",
                        image_path.display(),
                        cam.width,
                        cam.height
                    ),
                }
                .at(path));
            }
            Ok(FloorMask::Image {
                width: w,
                height: h,
                floor,
            })
        }
    }
}

/// The camera's calibration file, loaded; a file that states the image size (Tsai XML) must
/// agree with the site's.
fn calibration(cam: &RawCamera, path: &Path) -> Result<(CameraParams, Camera), SiteError> {
    let calibration_path = base(path).join(&cam.calibration);
    let loaded =
        camera_file::load_camera(&calibration_path).map_err(|e| SiteError::Calibration {
            file: path.to_path_buf(),
            camera: cam.name.clone(),
            source: Box::new(e),
        })?;
    if let Some((w, h)) = loaded.image_size {
        if (w, h) != (cam.width, cam.height) {
            return Err(Bad {
                field: camera_field(&cam.name, "width, height"),
                reason: format!(
                    "{}x{} differs from the image size {w}x{h} in {}",
                    cam.width,
                    cam.height,
                    calibration_path.display()
                ),
            }
            .at(path));
        }
    }
    Ok((loaded.params, loaded.camera))
}
