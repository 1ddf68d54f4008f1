//! ONNX writing and reading: the round trip, tract's own reading of the file,
//! a PyTorch-style graph written here, refused nodes and bad input.

use prost::Message;
use tract_onnx::pb::{
    attribute_proto::AttributeType, tensor_proto::DataType, tensor_shape_proto, type_proto,
    AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto,
    TensorShapeProto, TypeProto, ValueInfoProto,
};

use headway_policy_export::onnx::{self, OnnxError};
use headway_policy_export::reference::TractReference;
use headway_policy_export::FloatActor;

/// xorshift64* for test weights and states.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f32 {
        (lo + (hi - lo) * self.next()) as f32
    }
}

/// A 4-`hidden`-1 actor with PyTorch-default-like random weights.
fn random_actor(hidden: &[usize], seed: u64) -> FloatActor {
    let mut rng = Rng(seed | 1);
    let mut a = FloatActor::zeros(4, hidden);
    a.obs_offset = vec![10.0, 0.0, 30.0, 1.5];
    for d in &mut a.layers {
        let bound = 1.0 / (d.n_in as f64).sqrt();
        for w in d.weights.iter_mut().chain(d.bias.iter_mut()) {
            *w = rng.uniform(-bound, bound);
        }
    }
    a
}

fn states(n: usize, seed: u64) -> Vec<[f32; 4]> {
    let mut rng = Rng(seed | 1);
    (0..n)
        .map(|_| {
            [
                rng.uniform(0.0, 30.0),
                rng.uniform(-10.0, 10.0),
                rng.uniform(0.5, 200.0),
                rng.uniform(1.0, 2.0),
            ]
        })
        .collect()
}

#[test]
fn write_read_round_trip_is_exact_and_tract_agrees() {
    let actor = random_actor(&[64, 64], 7);
    let bytes = onnx::write(&actor).unwrap();
    let back = onnx::read_bytes(&bytes, "rt.onnx").unwrap();
    assert_eq!(back, actor);
    let tract = TractReference::from_bytes(&bytes, "rt.onnx").unwrap();
    let xs = states(2000, 3);
    let ys = tract.run(&xs).unwrap();
    let mut max = 0.0f32;
    for (x, y) in xs.iter().zip(&ys) {
        max = max.max((actor.act(x) - y).abs());
    }
    assert!(max < 1e-5, "tract vs FloatActor: {max}");
    // Dynamic batch: one state at a time gives the same numbers.
    for (x, y) in xs.iter().zip(&ys).take(20) {
        assert!((tract.run(&[*x]).unwrap()[0] - y).abs() < 1e-6);
    }
}

/// A float value `[batch, width]` (`batch` symbolic) for graph inputs and outputs.
fn value(name: &str, width: Option<i64>) -> ValueInfoProto {
    use tensor_shape_proto::dimension::Value;
    let dim = |v| tensor_shape_proto::Dimension {
        value: Some(v),
        ..Default::default()
    };
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto {
                    dim: vec![
                        dim(Value::DimParam("batch".into())),
                        match width {
                            Some(w) => dim(Value::DimValue(w)),
                            None => dim(Value::DimParam("features".into())),
                        },
                    ],
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// A float tensor in `float_data` (the other encoding besides `raw_data`).
fn tensor(name: &str, dims: &[i64], data: Vec<f32>) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Float as i32,
        float_data: data,
        ..Default::default()
    }
}

fn node(name: &str, op: &str, inputs: &[&str], output: &str) -> NodeProto {
    NodeProto {
        name: name.into(),
        op_type: op.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        ..Default::default()
    }
}

fn model(nodes: Vec<NodeProto>, init: Vec<TensorProto>, width: Option<i64>) -> Vec<u8> {
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "pytorch".into(),
        graph: Some(GraphProto {
            name: "main_graph".into(),
            node: nodes,
            initializer: init,
            input: vec![value("input", width)],
            output: vec![value("output", Some(1))],
            ..Default::default()
        }),
        ..Default::default()
    }
    .encode_to_vec()
}

/// The `[in, out]` (MatMul) layout of an actor layer.
fn transposed(d: &headway_policy_export::Dense) -> Vec<f32> {
    let mut t = vec![0.0; d.weights.len()];
    for j in 0..d.n_out {
        for i in 0..d.n_in {
            t[i * d.n_out + j] = d.weights[j * d.n_in + i];
        }
    }
    t
}

/// What `torch.onnx.export` writes for
/// `half * tanh(l3(relu(l2(relu(l1(x * inv_scale)))))) + centre`: a
/// `Mul` normalisation by a `Constant` node, `MatMul` with `[in, out]`
/// weights then `Add` of the bias, `Relu`, `Tanh`, `Mul`, `Add`.
fn pytorch_graph(a: &FloatActor, width: Option<i64>) -> Vec<u8> {
    let inv: Vec<f32> = a.obs_scale.iter().map(|s| 1.0 / s).collect();
    let mut nodes = vec![NodeProto {
        name: "/Constant".into(),
        op_type: "Constant".into(),
        output: vec!["/Constant_output_0".into()],
        attribute: vec![AttributeProto {
            name: "value".into(),
            r#type: AttributeType::Tensor as i32,
            t: Some(tensor("", &[4], inv)),
            ..Default::default()
        }],
        ..Default::default()
    }];
    nodes.push(node(
        "/Mul",
        "Mul",
        &["input", "/Constant_output_0"],
        "/Mul_output_0",
    ));
    let mut init = Vec::new();
    let mut x = "/Mul_output_0".to_string();
    for (l, d) in a.layers.iter().enumerate() {
        let (w, b) = (format!("onnx::MatMul_{l}"), format!("l{l}.bias"));
        init.push(tensor(&w, &[d.n_in as i64, d.n_out as i64], transposed(d)));
        init.push(tensor(&b, &[d.n_out as i64], d.bias.clone()));
        let (mm, add) = (
            format!("/l{l}/MatMul_output_0"),
            format!("/l{l}/Add_output_0"),
        );
        nodes.push(node(&format!("/l{l}/MatMul"), "MatMul", &[&x, &w], &mm));
        // PyTorch puts the bias first in the Add.
        nodes.push(node(&format!("/l{l}/Add"), "Add", &[&b, &mm], &add));
        let act = if l + 1 == a.layers.len() {
            "Tanh"
        } else {
            "Relu"
        };
        let y = format!("/{act}_{l}_output_0");
        nodes.push(node(&format!("/{act}_{l}"), act, &[&add], &y));
        x = y;
    }
    init.push(tensor("half", &[], vec![a.output.half_range]));
    init.push(tensor("centre", &[1], vec![a.output.centre]));
    nodes.push(node("/Mul_1", "Mul", &[&x, "half"], "/Mul_1_output_0"));
    nodes.push(node(
        "/Add_out",
        "Add",
        &["/Mul_1_output_0", "centre"],
        "output",
    ));
    model(nodes, init, width)
}

#[test]
fn a_pytorch_style_matmul_add_graph_reads_back() {
    let mut actor = random_actor(&[32, 16], 5);
    actor.obs_offset = vec![0.0; 4]; // the PyTorch graph has no Sub
    for width in [Some(4), None] {
        let bytes = pytorch_graph(&actor, width);
        let back = onnx::read_bytes(&bytes, "torch.onnx").unwrap();
        assert_eq!(back.hidden(), vec![32, 16]);
        assert_eq!(back.output, actor.output);
        for (got, want) in back.layers.iter().zip(&actor.layers) {
            assert_eq!(got.weights, want.weights);
            assert_eq!(got.bias, want.bias);
            assert_eq!(got.activation, want.activation);
        }
        // The scale is read as 1 / (1 / s): within an ulp or two.
        for (g, w) in back.obs_scale.iter().zip(&actor.obs_scale) {
            assert!((g - w).abs() <= 4.0 * f32::EPSILON * w.abs(), "{g} vs {w}");
        }
        // And tract, running the PyTorch graph itself, agrees with the reading.
        if width.is_some() {
            let tract = TractReference::from_bytes(&bytes, "torch.onnx").unwrap();
            let xs = states(500, 9);
            for (x, y) in xs.iter().zip(tract.run(&xs).unwrap()) {
                assert!((back.act(x) - y).abs() < 1e-5);
            }
        }
    }
}

#[test]
fn gemm_alpha_beta_and_no_trans_b_are_folded_in() {
    let actor = random_actor(&[8], 3);
    let d0 = &actor.layers[0];
    let d1 = &actor.layers[1];
    // Layer 0 as Gemm(transB = 0) with W stored [in, out] and alpha = 2,
    // beta = 0.5: feed W/2 and 2b.
    let w0: Vec<f32> = transposed(d0).iter().map(|w| w / 2.0).collect();
    let b0: Vec<f32> = d0.bias.iter().map(|b| b * 2.0).collect();
    let mut g0 = node("g0", "Gemm", &["input", "w0", "b0"], "z0");
    g0.attribute = vec![
        AttributeProto {
            name: "alpha".into(),
            r#type: AttributeType::Float as i32,
            f: 2.0,
            ..Default::default()
        },
        AttributeProto {
            name: "beta".into(),
            r#type: AttributeType::Float as i32,
            f: 0.5,
            ..Default::default()
        },
    ];
    let mut g1 = node("g1", "Gemm", &["h0", "w1", "b1"], "z1");
    g1.attribute = vec![AttributeProto {
        name: "transB".into(),
        r#type: AttributeType::Int as i32,
        i: 1,
        ..Default::default()
    }];
    let nodes = vec![
        node("sub", "Sub", &["input", "off"], "xc"),
        node("div", "Div", &["xc", "scale"], "xn"),
        {
            let mut g = g0;
            g.input[0] = "xn".into();
            g
        },
        node("r0", "Relu", &["z0"], "h0"),
        g1,
        node("t", "Tanh", &["z1"], "tz"),
        node("m", "Mul", &["tz", "half"], "mz"),
        node("a", "Add", &["mz", "centre"], "output"),
    ];
    let init = vec![
        tensor("off", &[1, 4], actor.obs_offset.clone()),
        tensor("scale", &[4], actor.obs_scale.clone()),
        tensor("w0", &[4, 8], w0),
        tensor("b0", &[1, 8], b0),
        tensor("w1", &[1, 8], d1.weights.clone()),
        tensor("b1", &[1], d1.bias.clone()),
        tensor("half", &[1], vec![3.0]),
        tensor("centre", &[1], vec![-1.0]),
    ];
    let bytes = model(nodes, init, Some(4));
    let back = onnx::read_bytes(&bytes, "gemm.onnx").unwrap();
    let tract = TractReference::from_bytes(&bytes, "gemm.onnx").unwrap();
    let xs = states(300, 4);
    for (x, y) in xs.iter().zip(tract.run(&xs).unwrap()) {
        assert!((back.act(x) - y).abs() < 1e-5);
        assert!((back.act(x) - actor.act(x)).abs() < 1e-5);
    }
}

#[test]
fn an_unsupported_node_is_refused_by_name_op_and_file() {
    let actor = random_actor(&[8], 1);
    let mut bytes_model = ModelProto::decode(&onnx::write(&actor).unwrap()[..]).unwrap();
    let g = bytes_model.graph.as_mut().unwrap();
    // Replace the hidden ReLU by a Sigmoid.
    let relu = g.node.iter_mut().find(|n| n.op_type == "Relu").unwrap();
    relu.op_type = "Sigmoid".into();
    relu.name = "layer0.sigmoid".into();
    let err = onnx::read_bytes(&bytes_model.encode_to_vec(), "sig.onnx").unwrap_err();
    match &err {
        OnnxError::Unsupported { node, op_type, .. } => {
            assert_eq!(
                (node.as_str(), op_type.as_str()),
                ("layer0.sigmoid", "Sigmoid")
            );
        }
        other => panic!("{other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.starts_with("sig.onnx: node 'layer0.sigmoid' (op Sigmoid) refused"),
        "{msg}"
    );

    // A hidden Tanh (supported op, unsupported place) is refused too.
    let mut m = ModelProto::decode(&onnx::write(&actor).unwrap()[..]).unwrap();
    let g = m.graph.as_mut().unwrap();
    g.node
        .iter_mut()
        .find(|n| n.op_type == "Relu")
        .unwrap()
        .op_type = "Tanh".into();
    let err = onnx::read_bytes(&m.encode_to_vec(), "tanh.onnx").unwrap_err();
    assert!(
        matches!(err, OnnxError::Unsupported { ref node, .. } if node == "layer1.gemm"),
        "{err}"
    );

    // A data-dependent operand (x * x) is not an affine map.
    let mut m = ModelProto::decode(&onnx::write(&actor).unwrap()[..]).unwrap();
    let g = m.graph.as_mut().unwrap();
    let div = g.node.iter_mut().find(|n| n.op_type == "Div").unwrap();
    div.input[1] = div.input[0].clone();
    let err = onnx::read_bytes(&m.encode_to_vec(), "sq.onnx").unwrap_err();
    assert!(err.to_string().contains("normalise_div"), "{err}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    // Missing file.
    let missing = dir.path().join("nope.onnx");
    let err = onnx::read(&missing).unwrap_err();
    assert!(matches!(err, OnnxError::Io { .. }));
    assert!(err.to_string().contains("nope.onnx"), "{err}");
    // Corrupt file: a valid model cut short.
    let bytes = onnx::write(&random_actor(&[8], 2)).unwrap();
    let cut = dir.path().join("cut.onnx");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = onnx::read(&cut).unwrap_err();
    assert!(matches!(err, OnnxError::Decode { .. }), "{err:?}");
    assert!(
        err.to_string().contains("cut.onnx: not an ONNX model"),
        "{err}"
    );
    assert!(TractReference::load(&cut).is_err());
    // Wrong input width: the graph declares 5 inputs, the weights read 4.
    let mut m = ModelProto::decode(&bytes[..]).unwrap();
    let input = &mut m.graph.as_mut().unwrap().input[0];
    let Some(type_proto::Value::TensorType(t)) = input.r#type.as_mut().unwrap().value.as_mut()
    else {
        panic!()
    };
    t.shape.as_mut().unwrap().dim[1].value =
        Some(tensor_shape_proto::dimension::Value::DimValue(5));
    let err = onnx::read_bytes(&m.encode_to_vec(), "w5.onnx").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("w5.onnx") && msg.contains("5"), "{msg}");
    // A declared output shape that differs from what the graph computes.
    let with_output_dims = |dims: &[i64]| {
        let mut m = ModelProto::decode(&bytes[..]).unwrap();
        let output = &mut m.graph.as_mut().unwrap().output[0];
        let Some(type_proto::Value::TensorType(t)) = output.r#type.as_mut().unwrap().value.as_mut()
        else {
            panic!()
        };
        let shape = t.shape.as_mut().unwrap();
        shape.dim.truncate(1);
        for &d in dims {
            shape.dim.push(tensor_shape_proto::Dimension {
                value: Some(tensor_shape_proto::dimension::Value::DimValue(d)),
                ..Default::default()
            });
        }
        m.encode_to_vec()
    };
    assert!(onnx::read_bytes(&with_output_dims(&[1]), "out1.onnx").is_ok());
    let err = onnx::read_bytes(&with_output_dims(&[3]), "out3.onnx").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("out3.onnx")
            && msg.contains("declared [batch, 3]")
            && msg.contains("[batch, 1]"),
        "{msg}"
    );
    let err = onnx::read_bytes(&with_output_dims(&[1, 1]), "rank3.onnx").unwrap_err();
    assert!(err.to_string().contains("rank 3"), "{err}");
    // A consistent 5-input actor reads, but is not a car-following policy.
    let five = FloatActor::zeros(5, &[8]);
    let p5 = dir.path().join("five.onnx");
    std::fs::write(&p5, onnx::write(&five).unwrap()).unwrap();
    assert_eq!(onnx::read(&p5).unwrap().n_inputs(), 5);
    let cfg = headway_policy_export::export::ExportConfig::default();
    let err = headway_policy_export::export::export(&p5, &[], None, &cfg, serde_json::Value::Null)
        .unwrap_err();
    assert!(format!("{err:#}").contains("5 inputs"), "{err:#}");
    // The tract runner refuses a state of the wrong width.
    let tract = TractReference::from_bytes(&bytes, "m.onnx").unwrap();
    assert!(tract
        .run(&[[1.0f32; 3]])
        .unwrap_err()
        .to_string()
        .contains("3 values"));
    // No output map (graph ends at Tanh) reads as [-1, 1]; a graph ending
    // at a ReLU is refused.
    let mut m = ModelProto::decode(&bytes[..]).unwrap();
    let g = m.graph.as_mut().unwrap();
    g.node.truncate(g.node.len() - 4); // drop Gemm, Tanh, Mul, Add of the head
    g.output[0].name = g.node.last().unwrap().output[0].clone();
    let err = onnx::read_bytes(&m.encode_to_vec(), "relu.onnx").unwrap_err();
    assert!(err.to_string().contains("must end in Tanh"), "{err}");
}
