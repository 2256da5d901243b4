//! Where each triangle's surface patches sit in its group's atlas, and which
//! group stores each element's view maps (spec: *Atlas*, *View groups*).

use super::chunks::{AtlasPlace, ViewPlace};
use crate::model::Geometry;

/// One size group's atlas.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroupLayout {
    /// Texels per side.
    pub s: u32,
    /// Triangles of the group, increasing.
    pub triangles: Vec<u32>,
    /// Elements whose view maps the group stores, increasing.
    pub elements: Vec<u32>,
    /// Blocks per page row.
    pub cols: u32,
    /// Block rows per page.
    pub rows: u32,
    /// Page width (3·s·cols).
    pub width: u32,
    /// Page height (s·rows).
    pub height: u32,
    /// Pages.
    pub pages: u32,
}

impl GroupLayout {
    /// The atlas of `n` triangles of class `s`: as many blocks per row and
    /// rows per page as fit in 4096 texels, shrunk to what `n` needs.
    pub fn new(s: u32, triangles: Vec<u32>, elements: Vec<u32>) -> GroupLayout {
        let s = s.max(1);
        let (cols, rows, pages) = crate::model::atlas_grid(s, triangles.len() as u32);
        GroupLayout {
            s,
            triangles,
            elements,
            cols,
            rows,
            width: 3 * s * cols,
            height: s * rows,
            pages,
        }
    }

    /// (page, x, y) of the block of the triangle at `rank` in the group.
    pub fn place(&self, rank: u32) -> (u32, u32, u32) {
        let per_page = self.cols * self.rows;
        let (page, r) = (rank / per_page, rank % per_page);
        (page, (r % self.cols) * 3 * self.s, (r / self.cols) * self.s)
    }
}

/// The whole archive's layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// One per size class.
    pub groups: Vec<GroupLayout>,
    /// Per triangle: its place in its group's atlas.
    pub places: Vec<AtlasPlace>,
    /// Per element: where its view maps are stored.
    pub views: Vec<ViewPlace>,
}

impl Layout {
    /// Computes the layout the writer uses.
    pub fn new(g: &Geometry) -> Layout {
        let nc = g.size_classes.len();
        let mut tris: Vec<Vec<u32>> = vec![Vec::new(); nc];
        for (t, &c) in g.triangle_class.iter().enumerate() {
            tris[c as usize].push(t as u32);
        }
        let mut elems: Vec<Vec<u32>> = vec![Vec::new(); nc];
        let mut views = Vec::with_capacity(g.elements.len());
        for (e, el) in g.elements.iter().enumerate() {
            let group = el
                .triangles
                .iter()
                .map(|&t| g.triangle_class[t as usize] as usize)
                .max()
                .unwrap_or(0);
            views.push(ViewPlace {
                group: group as u32,
                rank: elems[group].len() as u32,
            });
            elems[group].push(e as u32);
        }
        let groups: Vec<GroupLayout> = tris
            .into_iter()
            .zip(elems)
            .enumerate()
            .map(|(c, (t, e))| GroupLayout::new(g.size_classes[c], t, e))
            .collect();
        let mut places = vec![
            AtlasPlace {
                page: 0,
                x: 0,
                y: 0,
                rank: 0
            };
            g.triangles.len()
        ];
        for grp in &groups {
            for (rank, &t) in grp.triangles.iter().enumerate() {
                let (p, x, y) = grp.place(rank as u32);
                places[t as usize] = AtlasPlace {
                    page: p,
                    x,
                    y,
                    rank: rank as u32,
                };
            }
        }
        Layout {
            groups,
            places,
            views,
        }
    }
}
