//! ONNX actor → tract float reference → fixed-point `.hwp` policy blob (issue 4).
