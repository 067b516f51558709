//! The runner streams operator stacks from the store: each step reads one matrix of a stack of
//! N+1 straight from the mapped file. This checks the whole path on a stack shaped like a real
//! one (k-major, row-major matrices).

use bem_assembler::store::{MappedF64, create_aligned, write_contiguous_f64};

#[test]
fn every_matrix_of_a_stack_streams_back_from_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ops.h5");
    let (steps, n) = (31usize, 48usize);
    let value = |k: usize, i: usize, j: usize| (k as f64 + 1.0).recip() * ((i * n + j) as f64).cos();
    let mut data = Vec::with_capacity(steps * n * n);
    for k in 0..steps {
        for i in 0..n {
            for j in 0..n {
                data.push(value(k, i, j));
            }
        }
    }
    {
        let file = create_aligned(&path).unwrap();
        file.create_group("cq").unwrap();
        write_contiguous_f64(&file.group("cq").unwrap(), &path, "G", &[steps, n, n], &data).unwrap();
    }
    let stack = MappedF64::open(&path, "/cq/G").unwrap();
    assert_eq!(stack.shape(), &[steps, n, n]);
    for (k, matrix) in stack.as_slice().chunks_exact(n * n).enumerate() {
        for (idx, &v) in matrix.iter().enumerate() {
            assert_eq!(v.to_bits(), value(k, idx / n, idx % n).to_bits(), "k={k} idx={idx}");
        }
    }
}
