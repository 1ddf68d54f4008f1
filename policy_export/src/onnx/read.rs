//! [`read`]: any ONNX actor of the supported shape to a [`FloatActor`].
//!
//! The model is decoded with tract's ONNX protobuf types and its constants
//! with tract's tensor loader; the graph is then read as one chain from the
//! single input to the single output. Supported nodes:
//!
//! - `Gemm` (`transA = 0`; `transB`, `alpha`, `beta` folded in) and
//!   `MatMul` with constant `[in, out]` weights (a following `Add` is its bias);
//! - `Relu` after every hidden layer, `Tanh` after the last;
//! - `Add`, `Sub`, `Mul`, `Div` with a constant operand (scalar, `[n]` or
//!   `[1, n]`): before the first layer they are the input normalisation,
//!   after a layer they fold into its weights, after `Tanh` they are the
//!   output map;
//! - `Constant` (values used by the other nodes).
//!
//! Anything else is refused with an [`OnnxError::Unsupported`] naming the
//! node, its op type and the file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use prost::Message;
use tract_onnx::pb::{tensor_proto::DataType, type_proto, ModelProto, NodeProto, TensorProto};

use super::{OnnxError, SUPPORTED};
use crate::actor::{Activation, Dense, FloatActor, OutputMap};

/// Reads the ONNX actor at `path`.
///
/// ```
/// use headway_policy_export::{onnx, FloatActor};
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("actor.onnx");
/// std::fs::write(&path, onnx::write(&FloatActor::zeros(4, &[16])).unwrap()).unwrap();
/// assert_eq!(onnx::read(&path).unwrap().hidden(), vec![16]);
/// let err = onnx::read(&dir.path().join("missing.onnx")).unwrap_err();
/// assert!(err.to_string().contains("missing.onnx"));
/// ```
pub fn read(path: &Path) -> Result<FloatActor, OnnxError> {
    let bytes = std::fs::read(path).map_err(|e| OnnxError::Io {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Reader::new(path.to_path_buf(), path.parent().map(Path::to_path_buf)).read(&bytes)
}

/// Reads an ONNX actor from memory; `name` stands for the file in errors.
///
/// ```
/// let err = headway_policy_export::onnx::read_bytes(b"not protobuf at all", "x.onnx").unwrap_err();
/// assert!(err.to_string().starts_with("x.onnx: not an ONNX model"));
/// ```
pub fn read_bytes(bytes: &[u8], name: &str) -> Result<FloatActor, OnnxError> {
    Reader::new(PathBuf::from(name), None).read(bytes)
}

/// A running elementwise affine map `y = mul ⊙ x + add` (one entry per
/// feature), the state of the chain between two layers.
#[derive(Debug, Clone)]
struct Affine {
    mul: Vec<f64>,
    add: Vec<f64>,
}

impl Affine {
    fn identity(n: usize) -> Self {
        Self {
            mul: vec![1.0; n],
            add: vec![0.0; n],
        }
    }

    fn is_identity(&self) -> bool {
        self.mul.iter().all(|&m| m == 1.0) && self.add.iter().all(|&a| a == 0.0)
    }
}

/// Where the chain is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    /// Before the first layer: elementwise ops are the normalisation.
    Input,
    /// After a Gemm/MatMul, before its activation: ops fold into the layer.
    Linear,
    /// After a ReLU: ops fold into the next layer's inputs.
    Activated,
    /// After the Tanh: ops are the output map.
    Output,
}

/// Layer in `f64` while it is being assembled.
#[derive(Debug, Clone)]
struct Layer {
    n_in: usize,
    n_out: usize,
    /// `n_out × n_in`.
    w: Vec<f64>,
    b: Vec<f64>,
    activation: Option<Activation>,
}

/// One read.
struct Reader {
    file: PathBuf,
    dir: Option<PathBuf>,
    consts: HashMap<String, (Vec<usize>, Vec<f64>)>,
}

/// The elementwise ops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Elementwise {
    Add,
    Sub,
    Mul,
    Div,
}

impl Reader {
    fn new(file: PathBuf, dir: Option<PathBuf>) -> Self {
        Self {
            file,
            dir,
            consts: HashMap::new(),
        }
    }

    fn unsupported(&self, n: &NodeProto, index: usize, reason: impl Into<String>) -> OnnxError {
        OnnxError::Unsupported {
            file: self.file.clone(),
            node: node_name(n, index),
            op_type: n.op_type.clone(),
            reason: reason.into(),
        }
    }

    fn graph_error(&self, message: impl Into<String>) -> OnnxError {
        OnnxError::Graph {
            file: self.file.clone(),
            message: message.into(),
        }
    }

    /// Loads one constant tensor as `f64` values with its shape.
    fn load(&self, t: &TensorProto, what: &str) -> Result<(Vec<usize>, Vec<f64>), OnnxError> {
        let bad = |m: String| OnnxError::Graph {
            file: self.file.clone(),
            message: format!("constant '{what}': {m}"),
        };
        let resolver = tract_onnx::data_resolver::default();
        let dir = self.dir.as_deref().and_then(Path::to_str);
        let tensor = tract_onnx::tensor::load_tensor(&*resolver, t, dir)
            .map_err(|e| bad(format!("{e:#}")))?;
        let shape = tensor.shape().to_vec();
        let values: Vec<f64> = tensor
            .cast_to::<f64>()
            .map_err(|e| bad(format!("not numeric: {e:#}")))?
            .to_plain_array_view::<f64>()
            .map_err(|e| bad(format!("{e:#}")))?
            .iter()
            .copied()
            .collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("value {i} is not finite")));
        }
        Ok((shape, values))
    }

    fn read(mut self, bytes: &[u8]) -> Result<FloatActor, OnnxError> {
        let model = ModelProto::decode(bytes).map_err(|e| OnnxError::Decode {
            file: self.file.clone(),
            message: e.to_string(),
        })?;
        let graph = model
            .graph
            .as_ref()
            .ok_or_else(|| self.graph_error("the model has no graph"))?;
        if graph.node.is_empty() {
            return Err(self.graph_error("the graph has no nodes"));
        }
        for t in &graph.initializer {
            let c = self.load(t, &t.name)?;
            self.consts.insert(t.name.clone(), c);
        }
        // Constant nodes, wherever they sit (the ONNX order is topological).
        for (i, n) in graph.node.iter().enumerate() {
            if n.op_type != "Constant" {
                continue;
            }
            let t = n
                .attribute
                .iter()
                .find(|a| a.name == "value")
                .and_then(|a| a.t.as_ref())
                .ok_or_else(|| self.unsupported(n, i, "only Constant with a tensor 'value'"))?;
            let c = self.load(t, &node_name(n, i))?;
            for o in &n.output {
                self.consts.insert(o.clone(), c.clone());
            }
        }
        let inputs: Vec<_> = graph
            .input
            .iter()
            .filter(|v| !self.consts.contains_key(&v.name))
            .collect();
        let input = match inputs.as_slice() {
            [one] => *one,
            other => {
                return Err(self.graph_error(format!(
                    "expected one (non-constant) input, found {}",
                    other.len()
                )))
            }
        };
        let declared_width = self.check_input(input)?;
        let output_info = match graph.output.as_slice() {
            [one] => one,
            other => {
                return Err(self.graph_error(format!("expected one output, found {}", other.len())))
            }
        };
        let output = output_info.name.clone();

        let mut current = input.name.clone();
        let mut stage = Stage::Input;
        let mut width: Option<usize> = declared_width;
        let mut affine: Option<Affine> = declared_width.map(Affine::identity);
        let mut norm: Option<Affine> = None;
        let mut layers: Vec<Layer> = Vec::new();
        for (i, n) in graph.node.iter().enumerate() {
            if n.op_type == "Constant" {
                continue;
            }
            if !n.domain.is_empty() && n.domain != "ai.onnx" {
                return Err(self.unsupported(n, i, format!("domain '{}'", n.domain)));
            }
            if n.output.len() != 1 {
                return Err(self.unsupported(n, i, "nodes must have exactly one output"));
            }
            let data_pos: Vec<usize> = n
                .input
                .iter()
                .enumerate()
                .filter(|(_, s)| **s == current)
                .map(|(k, _)| k)
                .collect();
            if data_pos.len() != 1 {
                return Err(self.unsupported(
                    n,
                    i,
                    format!(
                        "it does not read the running value '{current}' exactly once \
                         (the actor must be one chain from input to output)"
                    ),
                ));
            }
            let data_pos = data_pos[0];
            for (k, s) in n.input.iter().enumerate() {
                if k != data_pos && !s.is_empty() && !self.consts.contains_key(s) {
                    return Err(self.unsupported(
                        n,
                        i,
                        format!("input '{s}' is neither the running value nor a constant"),
                    ));
                }
            }
            match n.op_type.as_str() {
                "Gemm" | "MatMul" => {
                    if stage == Stage::Linear {
                        return Err(self.unsupported(
                            n,
                            i,
                            "two linear layers without an activation between them",
                        ));
                    }
                    if stage == Stage::Output {
                        return Err(self.unsupported(
                            n,
                            i,
                            "a layer after Tanh (tanh only as the head)",
                        ));
                    }
                    if data_pos != 0 {
                        return Err(self.unsupported(
                            n,
                            i,
                            "the running value must be the first operand (x · W)",
                        ));
                    }
                    let layer = self.linear(n, i, width)?;
                    let mut pending = affine
                        .take()
                        .unwrap_or_else(|| Affine::identity(layer.n_in));
                    if pending.mul.len() == 1 && layer.n_in > 1 {
                        // Only scalar constants so far (the input width was symbolic).
                        pending = Affine {
                            mul: vec![pending.mul[0]; layer.n_in],
                            add: vec![pending.add[0]; layer.n_in],
                        };
                    }
                    if pending.mul.len() != layer.n_in {
                        return Err(self.unsupported(
                            n,
                            i,
                            format!(
                                "weights read {} features, the running value has {}",
                                layer.n_in,
                                pending.mul.len()
                            ),
                        ));
                    }
                    let mut layer = layer;
                    if stage == Stage::Input {
                        norm = Some(pending);
                    } else if !pending.is_identity() {
                        fold_input_affine(&mut layer, &pending);
                    }
                    width = Some(layer.n_out);
                    affine = Some(Affine::identity(layer.n_out));
                    layers.push(layer);
                    stage = Stage::Linear;
                }
                "Relu" | "Tanh" => {
                    if stage != Stage::Linear {
                        return Err(self.unsupported(
                            n,
                            i,
                            "an activation must follow a Gemm/MatMul layer (and its elementwise ops)",
                        ));
                    }
                    let Some(layer) = layers.last_mut() else {
                        return Err(self.unsupported(n, i, "activation before any layer"));
                    };
                    if let Some(a) = affine.take() {
                        fold_output_affine(layer, &a);
                    }
                    affine = width.map(Affine::identity);
                    if n.op_type == "Relu" {
                        layer.activation = Some(Activation::Relu);
                        stage = Stage::Activated;
                    } else {
                        layer.activation = Some(Activation::Tanh);
                        stage = Stage::Output;
                    }
                }
                "Add" | "Sub" | "Mul" | "Div" => {
                    let op = match n.op_type.as_str() {
                        "Add" => Elementwise::Add,
                        "Sub" => Elementwise::Sub,
                        "Mul" => Elementwise::Mul,
                        _ => Elementwise::Div,
                    };
                    if n.input.len() != 2 {
                        return Err(self.unsupported(n, i, "needs two operands"));
                    }
                    let other = &n.input[1 - data_pos];
                    let (shape, values) = self.consts.get(other).cloned().ok_or_else(|| {
                        self.unsupported(n, i, format!("operand '{other}' is not a constant"))
                    })?;
                    let k = self.broadcast(n, i, &shape, &values, width)?;
                    if width.is_none() && k.len() > 1 {
                        width = Some(k.len());
                    }
                    let a = affine.get_or_insert_with(|| Affine::identity(k.len()));
                    if a.mul.len() == 1 && k.len() > 1 {
                        *a = Affine {
                            mul: vec![a.mul[0]; k.len()],
                            add: vec![a.add[0]; k.len()],
                        };
                    }
                    let k = if k.len() == 1 {
                        vec![k[0]; a.mul.len()]
                    } else {
                        k
                    };
                    apply_elementwise(a, op, &k, data_pos == 0)
                        .map_err(|why| self.unsupported(n, i, why))?;
                }
                other => {
                    return Err(self.unsupported(
                        n,
                        i,
                        format!("op type {other} is not supported (supported: {SUPPORTED})"),
                    ))
                }
            }
            current = n.output[0].clone();
        }
        if current != output {
            return Err(self.graph_error(format!(
                "the chain ends at '{current}', not at the graph output '{output}'"
            )));
        }
        if stage != Stage::Output {
            return Err(self.graph_error(
                "the actor must end in Tanh followed only by the output map (Mul/Add)",
            ));
        }
        self.check_output(output_info, width)?;
        self.finish(norm, layers, affine)
    }

    /// Checks the graph input: float, rank 2 `[batch, width]`; returns the
    /// width if it is fixed.
    fn check_input(
        &self,
        input: &tract_onnx::pb::ValueInfoProto,
    ) -> Result<Option<usize>, OnnxError> {
        let Some(type_proto::Value::TensorType(t)) =
            input.r#type.as_ref().and_then(|t| t.value.as_ref())
        else {
            return Err(self.graph_error(format!("input '{}' is not a tensor", input.name)));
        };
        if t.elem_type != DataType::Float as i32 {
            return Err(self.graph_error(format!(
                "input '{}' has element type {} (expected float32)",
                input.name,
                DataType::try_from(t.elem_type)
                    .map(|d| d.as_str_name().to_string())
                    .unwrap_or_else(|_| t.elem_type.to_string())
            )));
        }
        let Some(shape) = &t.shape else {
            return Ok(None);
        };
        if shape.dim.len() != 2 {
            return Err(self.graph_error(format!(
                "input '{}' has rank {} (expected [batch, inputs])",
                input.name,
                shape.dim.len()
            )));
        }
        use tract_onnx::pb::tensor_shape_proto::dimension::Value;
        Ok(match &shape.dim[1].value {
            Some(Value::DimValue(v)) if *v > 0 => Some(*v as usize),
            Some(Value::DimValue(v)) => {
                return Err(self.graph_error(format!("input '{}' has width {v}", input.name)))
            }
            _ => None,
        })
    }

    /// Checks the graph output's declared type and shape, when it has one,
    /// against what the graph computes: float, rank 2 `[batch, width]` with
    /// `width` the running width at the end of the chain (1 for an actor).
    fn check_output(
        &self,
        output: &tract_onnx::pb::ValueInfoProto,
        width: Option<usize>,
    ) -> Result<(), OnnxError> {
        let Some(type_proto::Value::TensorType(t)) =
            output.r#type.as_ref().and_then(|t| t.value.as_ref())
        else {
            return Ok(());
        };
        if t.elem_type != DataType::Float as i32 {
            return Err(self.graph_error(format!(
                "output '{}' is declared with element type {} (the graph computes float32)",
                output.name,
                DataType::try_from(t.elem_type)
                    .map(|d| d.as_str_name().to_string())
                    .unwrap_or_else(|_| t.elem_type.to_string())
            )));
        }
        let Some(shape) = &t.shape else {
            return Ok(());
        };
        if shape.dim.len() != 2 {
            return Err(self.graph_error(format!(
                "output '{}' is declared with rank {} (the graph computes [batch, 1])",
                output.name,
                shape.dim.len()
            )));
        }
        use tract_onnx::pb::tensor_shape_proto::dimension::Value;
        if let (Some(Value::DimValue(v)), Some(w)) = (&shape.dim[1].value, width) {
            if usize::try_from(*v).ok() != Some(w) {
                return Err(self.graph_error(format!(
                    "output '{}' is declared [batch, {v}], but the graph computes [batch, {w}]",
                    output.name
                )));
            }
        }
        Ok(())
    }

    /// A Gemm or MatMul as a layer (`n_out × n_in` weights, bias).
    fn linear(&self, n: &NodeProto, i: usize, width: Option<usize>) -> Result<Layer, OnnxError> {
        let get = |k: usize| -> Option<&(Vec<usize>, Vec<f64>)> {
            n.input
                .get(k)
                .filter(|s| !s.is_empty())
                .and_then(|s| self.consts.get(s))
        };
        let (b_shape, b_vals) =
            get(1).ok_or_else(|| self.unsupported(n, i, "the weights must be a constant"))?;
        if b_shape.len() != 2 {
            return Err(self.unsupported(
                n,
                i,
                format!("weights of shape {b_shape:?} (expected 2-D)"),
            ));
        }
        let (mut alpha, mut beta, mut trans_b) = (1.0f64, 1.0f64, false);
        if n.op_type == "Gemm" {
            if n.input.len() > 3 {
                return Err(self.unsupported(n, i, "Gemm with more than 3 inputs"));
            }
            for a in &n.attribute {
                match a.name.as_str() {
                    "alpha" => alpha = f64::from(a.f),
                    "beta" => beta = f64::from(a.f),
                    "transB" => trans_b = a.i != 0,
                    "transA" if a.i != 0 => {
                        return Err(self.unsupported(n, i, "transA = 1 (the batch must be rows)"))
                    }
                    "transA" => {}
                    other => return Err(self.unsupported(n, i, format!("attribute '{other}'"))),
                }
            }
        } else if n.input.len() != 2 {
            return Err(self.unsupported(n, i, "MatMul needs two inputs"));
        }
        let (n_in, n_out) = if trans_b {
            (b_shape[1], b_shape[0])
        } else {
            (b_shape[0], b_shape[1])
        };
        if let Some(w) = width {
            if w != n_in {
                return Err(self.unsupported(
                    n,
                    i,
                    format!("weights of shape {b_shape:?} read {n_in} features, the running value has {w}"),
                ));
            }
        }
        let mut w = vec![0.0; n_in * n_out];
        for j in 0..n_out {
            for k in 0..n_in {
                let v = if trans_b {
                    b_vals[j * n_in + k]
                } else {
                    b_vals[k * n_out + j]
                };
                w[j * n_in + k] = alpha * v;
            }
        }
        let mut b = vec![0.0; n_out];
        if n.op_type == "Gemm" {
            if let Some((c_shape, c_vals)) = get(2) {
                let c = self.broadcast(n, i, c_shape, c_vals, Some(n_out))?;
                for (bj, &cj) in b.iter_mut().zip(c.iter().cycle()) {
                    *bj = beta * cj;
                }
            } else if n.input.len() == 3 && !n.input[2].is_empty() {
                return Err(self.unsupported(n, i, "the bias must be a constant"));
            }
        }
        Ok(Layer {
            n_in,
            n_out,
            w,
            b,
            activation: None,
        })
    }

    /// A constant operand broadcast over the features: a scalar, `[n]` or
    /// `[1, n]` (any number of leading 1s) with `n` the width (or 1).
    fn broadcast(
        &self,
        n: &NodeProto,
        i: usize,
        shape: &[usize],
        values: &[f64],
        width: Option<usize>,
    ) -> Result<Vec<f64>, OnnxError> {
        let lead_ones = shape.len() <= 1 || shape[..shape.len() - 1].iter().all(|&d| d == 1);
        let len = shape.last().copied().unwrap_or(1);
        if !lead_ones || values.len() != len {
            return Err(self.unsupported(
                n,
                i,
                format!("constant of shape {shape:?} (only a scalar, [n] or [1, n] broadcast over the features)"),
            ));
        }
        if let Some(w) = width {
            if len != 1 && len != w {
                return Err(self.unsupported(
                    n,
                    i,
                    format!("constant of length {len} for {w} features"),
                ));
            }
        }
        Ok(values.to_vec())
    }

    /// The actor from the read parts.
    fn finish(
        &self,
        norm: Option<Affine>,
        mut layers: Vec<Layer>,
        out: Option<Affine>,
    ) -> Result<FloatActor, OnnxError> {
        let norm = norm.ok_or_else(|| self.graph_error("no Gemm/MatMul layer"))?;
        let mut obs_offset = Vec::new();
        let mut obs_scale = Vec::new();
        for (k, (&m, &c)) in norm.mul.iter().zip(&norm.add).enumerate() {
            if m == 0.0 {
                return Err(
                    self.graph_error(format!("the normalisation multiplies input {k} by 0"))
                );
            }
            // x_n = m x + c = (x - offset) / scale.
            obs_scale.push((1.0 / m) as f32);
            obs_offset.push((-c / m) as f32);
        }
        let out = out.unwrap_or_else(|| Affine::identity(1));
        let (mut half, centre) = (out.mul[0], out.add[0]);
        if half < 0.0 {
            // c + m·tanh(z) = c + (−m)·tanh(−z): negate the last layer.
            if let Some(last) = layers.last_mut() {
                last.w.iter_mut().for_each(|v| *v = -*v);
                last.b.iter_mut().for_each(|v| *v = -*v);
            }
            half = -half;
        }
        let layers = layers
            .into_iter()
            .map(|l| Dense {
                n_in: l.n_in,
                n_out: l.n_out,
                weights: l.w.iter().map(|&v| v as f32).collect(),
                bias: l.b.iter().map(|&v| v as f32).collect(),
                activation: l.activation.unwrap_or(Activation::Relu),
            })
            .collect();
        let actor = FloatActor {
            obs_offset,
            obs_scale,
            layers,
            output: OutputMap {
                centre: centre as f32,
                half_range: half as f32,
            },
        };
        actor.validate().map_err(|e| OnnxError::Shape {
            file: self.file.clone(),
            source: e,
        })?;
        Ok(actor)
    }
}

/// `name` of the node, or `#index` when it has none.
fn node_name(n: &NodeProto, index: usize) -> String {
    if n.name.is_empty() {
        format!("#{index} (unnamed)")
    } else {
        n.name.clone()
    }
}

/// `y = a(x) op k` (data first) or `y = k op a(x)` (data second), on the
/// running affine map `a`.
fn apply_elementwise(
    a: &mut Affine,
    op: Elementwise,
    k: &[f64],
    data_first: bool,
) -> Result<(), String> {
    for ((m, c), &kv) in a.mul.iter_mut().zip(a.add.iter_mut()).zip(k) {
        match (op, data_first) {
            (Elementwise::Add, _) => *c += kv,
            (Elementwise::Sub, true) => *c -= kv,
            (Elementwise::Sub, false) => {
                *m = -*m;
                *c = kv - *c;
            }
            (Elementwise::Mul, _) => {
                *m *= kv;
                *c *= kv;
            }
            (Elementwise::Div, true) => {
                if kv == 0.0 {
                    return Err("division by a zero constant".into());
                }
                *m /= kv;
                *c /= kv;
            }
            (Elementwise::Div, false) => {
                return Err("constant divided by the running value (not affine)".into())
            }
        }
    }
    Ok(())
}

/// Folds `y = m ⊙ (W x + b) + c` into the layer.
fn fold_output_affine(layer: &mut Layer, a: &Affine) {
    for j in 0..layer.n_out {
        let (m, c) = (a.mul[j], a.add[j]);
        for v in &mut layer.w[j * layer.n_in..(j + 1) * layer.n_in] {
            *v *= m;
        }
        layer.b[j] = m * layer.b[j] + c;
    }
}

/// Folds an affine map on the layer's inputs: `W (m ⊙ h + c) + b`.
fn fold_input_affine(layer: &mut Layer, a: &Affine) {
    for j in 0..layer.n_out {
        let row = &mut layer.w[j * layer.n_in..(j + 1) * layer.n_in];
        let mut shift = 0.0;
        for (k, v) in row.iter_mut().enumerate() {
            shift += *v * a.add[k];
            *v *= a.mul[k];
        }
        layer.b[j] += shift;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_ops_compose_like_the_arithmetic() {
        let mut a = Affine::identity(1);
        // ((x - 2) / 4) * 3 + 1, then 10 - that.
        apply_elementwise(&mut a, Elementwise::Sub, &[2.0], true).unwrap();
        apply_elementwise(&mut a, Elementwise::Div, &[4.0], true).unwrap();
        apply_elementwise(&mut a, Elementwise::Mul, &[3.0], false).unwrap();
        apply_elementwise(&mut a, Elementwise::Add, &[1.0], true).unwrap();
        apply_elementwise(&mut a, Elementwise::Sub, &[10.0], false).unwrap();
        let x = 7.0;
        let want = 10.0 - (((x - 2.0) / 4.0) * 3.0 + 1.0);
        assert!((a.mul[0] * x + a.add[0] - want).abs() < 1e-12);
        assert!(apply_elementwise(&mut a, Elementwise::Div, &[1.0], false).is_err());
        assert!(apply_elementwise(&mut a, Elementwise::Div, &[0.0], true).is_err());
    }
}
