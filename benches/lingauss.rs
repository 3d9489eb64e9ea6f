// placeholder: replaced by the helper writing this benchmark
fn main() {}
