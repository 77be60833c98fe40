//! safetensors I/O for flat f32 buffers: named tensors out, checked tensors in.

use super::Tensor;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::{BTreeMap, HashMap};

/// Little-endian bytes of `xs` (safetensors stores little-endian).
pub fn f32_bytes(xs: &[f32]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// One tensor to write: its name, shape and data.
pub struct Out<'a> {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: &'a [f32],
}

/// The tensors of `layout` (named by it) over the buffer `params`, with `prefix` prepended to
/// every name (`""` for the plain names).
pub fn named<'a>(prefix: &str, layout: &[Tensor], params: &'a [f32]) -> Vec<Out<'a>> {
    layout
        .iter()
        .map(|t| Out {
            name: format!("{prefix}{}", t.name),
            shape: t.shape.clone(),
            data: &params[t.offset..t.offset + t.len],
        })
        .collect()
}

/// The one metadata key navtui writes. safetensors keeps metadata in a `HashMap`, whose
/// order changes from process to process; one key holding a sorted JSON object keeps the
/// file's bytes a function of its contents.
pub const METADATA_KEY: &str = "navtui";

pub fn serialize(
    tensors: &[Out<'_>],
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>, String> {
    let mut md = HashMap::new();
    md.insert(
        METADATA_KEY.to_string(),
        serde_json::to_string(metadata).map_err(|e| e.to_string())?,
    );
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|t| (t.name.clone(), t.shape.clone(), f32_bytes(t.data)))
        .collect();
    let views: Vec<(String, TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, b)| {
            TensorView::new(Dtype::F32, s.clone(), b)
                .map(|v| (n.clone(), v))
                .map_err(|e| format!("tensor {n}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    safetensors::serialize(views, Some(md)).map_err(|e| e.to_string())
}

/// A parsed file: look tensors up by name with their expected shape.
pub struct Loaded<'a> {
    st: SafeTensors<'a>,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Loaded<'a> {
    pub fn parse(bytes: &'a [u8]) -> Result<Loaded<'a>, String> {
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| format!("not a safetensors file: {e}"))?;
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
        let metadata = match meta.metadata().as_ref().and_then(|m| m.get(METADATA_KEY)) {
            Some(json) => serde_json::from_str(json)
                .map_err(|e| format!("bad {METADATA_KEY} metadata: {e}"))?,
            None => BTreeMap::new(),
        };
        Ok(Loaded { st, metadata })
    }

    pub fn names(&self) -> Vec<String> {
        let mut n: Vec<String> = self.st.names().into_iter().map(String::from).collect();
        n.sort();
        n
    }

    /// Whether the file has a tensor `name`.
    pub fn holds(&self, name: &str) -> bool {
        self.st.tensor(name).is_ok()
    }

    /// Copies tensor `name`, which must be f32 of `shape`, into `out`.
    pub fn read_into(&self, name: &str, shape: &[usize], out: &mut [f32]) -> Result<(), String> {
        let t = self
            .st
            .tensor(name)
            .map_err(|_| format!("missing tensor `{name}`"))?;
        if t.dtype() != Dtype::F32 {
            return Err(format!(
                "tensor `{name}`: dtype {:?}, expected F32",
                t.dtype()
            ));
        }
        if t.shape() != shape {
            return Err(format!(
                "tensor `{name}`: shape {:?}, expected {shape:?}",
                t.shape()
            ));
        }
        for (o, b) in out.iter_mut().zip(t.data().chunks_exact(4)) {
            *o = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        Ok(())
    }

    /// Reads every tensor of `layout` (names prefixed by `prefix`) into `params`.
    pub fn read_layout(
        &self,
        prefix: &str,
        layout: &[Tensor],
        params: &mut [f32],
    ) -> Result<(), String> {
        for t in layout {
            self.read_into(
                &format!("{prefix}{}", t.name),
                &t.shape,
                &mut params[t.offset..t.offset + t.len],
            )?;
        }
        Ok(())
    }
}
