//! `path.geojson`: a flown path as an RFC 7946 FeatureCollection that any map viewer
//! opens — one LineString in longitude/latitude (WGS-84, degrees) with per-vertex values
//! as arrays in its properties, and named points (home, the last point of safe return…).

use std::path::Path;

use geojson::{Feature, FeatureCollection, Geometry, JsonObject, JsonValue, Position};

use crate::error::{ReportError, Result};
use crate::write::write_json;

/// A path in longitude/latitude with per-vertex columns.
#[derive(Debug, Clone, Default)]
pub struct GeoPath {
    /// The LineString's `name` property.
    pub name: String,
    /// Longitude of each vertex \[deg\].
    pub lon_deg: Vec<f64>,
    /// Latitude of each vertex \[deg\].
    pub lat_deg: Vec<f64>,
    /// Per-vertex values (`time_s`, `soc`, …), each as long as the vertices: written as
    /// arrays in the LineString's properties (RFC 7946 has no per-vertex attributes).
    pub columns: Vec<(String, Vec<f64>)>,
    /// Further properties of the LineString.
    pub properties: JsonObject,
    /// Named points, each its own Point feature.
    pub points: Vec<GeoPoint>,
}

/// A named point of a [`GeoPath`].
#[derive(Debug, Clone, Default)]
pub struct GeoPoint {
    /// Longitude \[deg\].
    pub lon_deg: f64,
    /// Latitude \[deg\].
    pub lat_deg: f64,
    /// Its properties (`name` first).
    pub properties: JsonObject,
}

impl GeoPath {
    /// The FeatureCollection: the LineString first, then the points.
    pub fn feature_collection(&self) -> Result<FeatureCollection> {
        let n = self.lon_deg.len();
        if self.lat_deg.len() != n || n < 2 {
            return Err(ReportError::Serialize {
                path: Default::default(),
                message: format!(
                    "a path needs at least 2 vertices with one latitude each, got {n} and {}",
                    self.lat_deg.len()
                ),
            });
        }
        let coords: Vec<Position> = self
            .lon_deg
            .iter()
            .zip(&self.lat_deg)
            .map(|(&lon, &lat)| Position::from([lon, lat]))
            .collect();
        let mut props = JsonObject::new();
        props.insert("name".into(), JsonValue::from(self.name.clone()));
        for (k, v) in &self.properties {
            props.insert(k.clone(), v.clone());
        }
        for (name, col) in &self.columns {
            if col.len() != n {
                return Err(ReportError::Serialize {
                    path: Default::default(),
                    message: format!("column `{name}` has {} values for {n} vertices", col.len()),
                });
            }
            props.insert(name.clone(), JsonValue::from(col.clone()));
        }
        let mut features = vec![feature(Geometry::new_line_string(coords), props)];
        for p in &self.points {
            let geometry = Geometry::new_point([p.lon_deg, p.lat_deg]);
            features.push(feature(geometry, p.properties.clone()));
        }
        Ok(FeatureCollection {
            bbox: None,
            features,
            foreign_members: None,
        })
    }

    /// Writes the FeatureCollection to `path` (refusing NaN and infinities, as every
    /// JSON sortie writes).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let fc = self.feature_collection().map_err(|e| match e {
            ReportError::Serialize { message, .. } => ReportError::Serialize {
                path: path.to_path_buf(),
                message,
            },
            e => e,
        })?;
        write_json(path, &fc)
    }
}

fn feature(geometry: Geometry, properties: JsonObject) -> Feature {
    Feature {
        bbox: None,
        geometry: Some(geometry),
        id: None,
        properties: Some(properties),
        foreign_members: None,
    }
}
