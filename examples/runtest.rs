use hetsearch::config::Scenario;
use std::sync::Arc;
#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let o: Vec<String> = std::env::args().skip(1).collect();
    let s = Arc::new(Scenario::default_with(&o).unwrap());
    let t = std::time::Instant::now();
    let r = hetsearch::runtime::tasks::run(s, &mut ()).await.unwrap();
    println!(
        "ticks {} all {:?} marked {:?} false {} wall {:.3} tps {:.0} err {:?} lost {:?}",
        r.ticks,
        r.ticks_to_mark_all(),
        r.marked_at,
        r.false_marks,
        r.wall_seconds,
        r.ticks as f64 / r.wall_seconds,
        r.final_error,
        r.lost
    );
    println!("msgs {:?}", r.messages());
    let _ = t;
}
