//! Terrain grids out as GeoTIFF (through GDAL): the DTM and DSM a LiDAR run built, so a GIS can
//! open what the mission was planned and checked against.

use std::path::Path;

use gdal::raster::{Buffer, RasterCreationOptions};
use gdal::spatial_ref::SpatialRef;

use crate::geo::{GeoRef, Projection};
use crate::terrain::GridCloud;
use crate::{Error, Result};

/// Nodata value written for unknown nodes.
pub const NODATA: f64 = -9999.0;

/// Writes `values` (on `grid`'s nodes, row-major from the south, `NaN` = unknown) as a float32
/// GeoTIFF (tiled, DEFLATE) at `path`, georeferenced in the run's frame: the local transverse
/// Mercator (or the source's projected CRS, offset back to its own coordinates). Written to a
/// temporary name and renamed, like every result file.
pub fn write_geotiff(path: &Path, grid: &GridCloud, values: &[f64], georef: Option<&GeoRef>) -> Result<()> {
    crate::geo::crs::init_gdal();
    let (nx, ny) = (grid.nx, grid.ny);
    if values.len() != nx * ny {
        return Err(Error::input("raster", format!("{} values for a {nx} × {ny} grid", values.len())));
    }
    let err = |e: gdal::errors::GdalError| Error::io(path, std::io::Error::other(e.to_string()));
    let tmp = path.with_extension("tif.partial");
    let opts = RasterCreationOptions::from_iter(["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3"]);
    let drv = gdal::DriverManager::get_driver_by_name("GTiff").map_err(err)?;
    let mut ds = drv.create_with_band_type_with_options::<f32, _>(&tmp, nx, ny, 1, &opts).map_err(err)?;
    // GeoTIFF rows run from the north; node (i, j) is the centre of pixel (i, ny − 1 − j).
    let (mut ox, mut oy, mut unit) = (grid.x0, grid.y(ny - 1), 1.0);
    if let Some(g) = georef {
        if let Projection::Projected { e0, n0, unit_m, .. } = &g.projection {
            unit = 1.0 / unit_m;
            ox = e0 + grid.x0 * unit;
            oy = n0 + grid.y(ny - 1) * unit;
        }
        let srs = SpatialRef::from_definition(&g.definition()).map_err(err)?;
        ds.set_spatial_ref(&srs).map_err(err)?;
    }
    let (px, py) = (grid.dx * unit, grid.dy * unit);
    ds.set_geo_transform(&[ox - 0.5 * px, px, 0.0, oy + 0.5 * py, 0.0, -py]).map_err(err)?;
    let mut data = Vec::with_capacity(nx * ny);
    for r in 0..ny {
        let j = ny - 1 - r;
        data.extend((0..nx).map(|i| {
            let v = values[j * nx + i];
            if v.is_finite() { v as f32 } else { NODATA as f32 }
        }));
    }
    let mut band = ds.rasterband(1).map_err(err)?;
    band.set_no_data_value(Some(NODATA)).map_err(err)?;
    band.write((0, 0), (nx, ny), &mut Buffer::new((nx, ny), data)).map_err(err)?;
    drop(band);
    ds.flush_cache().map_err(err)?;
    drop(ds);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
