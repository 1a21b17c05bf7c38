//! Criterion benches of the node's output work (what `wheelrail bench --node` reports as
//! "messages" and "recording", two threads in the node, here one after the other): one
//! simulated second at the defaults (20 chunks of 50 ms of a solved run, one wheelset) built
//! into messages (`OutputBuilder::build`: the `signals` chunks, the decimated `axle_box/imu`
//! and `contact_force`), written into CDR in one reused buffer and recorded to a bag as the
//! node does; and the pieces of it on their own: the anti-alias FIR over one second, the CDR
//! of one 500-sample `signals` message through serde and through its own writer. Compare the
//! first with the two threads' shares of the wall time in `bench --node` (120 s simulated
//! there).

use criterion::{criterion_group, criterion_main, Criterion};
use wheelrail::config::{excitation_from_config, Config};
use wheelrail::engine::{Chunk, GreensMatrixSolver, Model};
use wheelrail::record::{BagWriter, QosProfile, TopicInfo};
use wheelrail::ros::msgs::{schema_text, to_cdr, Interface, SignalChunk};
use wheelrail::ros::outputs::OutputBuilder;
use wheelrail::sensor::Decimator;

fn benches(c: &mut Criterion) {
    let config = Config::paper_default();
    let model = Model::from_config(&config);
    let excitation = excitation_from_config(&config, None, None).unwrap();
    let fs = model.numerics.sample_rate;
    let static_force = model.axles[0].static_load;
    let mut solver =
        GreensMatrixSolver::new(model, std::slice::from_ref(&excitation), config.run.speed)
            .unwrap();
    let samples = (config.node.chunk * fs).round() as usize;
    let chunks: Vec<Chunk> = (0..20)
        .map(|_| solver.advance(samples).unwrap().remove(0))
        .collect();

    let directory = std::env::temp_dir().join(format!("wheelrail-bench-{}", std::process::id()));
    let mut bag = BagWriter::create(&directory, config.node.record.bag_options()).unwrap();
    let mut topic = |name: &str, package: &str, ty: &str| {
        bag.add_topic(
            TopicInfo {
                name: name.into(),
                type_name: format!("{package}/msg/{ty}"),
                qos: QosProfile::reliable_volatile(config.node.qos_depth),
            },
            schema_text(&format!("{package}/{ty}")),
        )
    };
    let signals = topic("/wheel_rail/signals", "wheel_rail_msgs", "SignalChunk");
    let imu = topic("/wheel_rail/axle_box/imu", "sensor_msgs", "Imu");
    let force = topic(
        "/wheel_rail/contact_force",
        "geometry_msgs",
        "WrenchStamped",
    );
    let mut log_time = 0u64;
    let mut payload = Vec::new();
    c.bench_function("node_outputs_one_second_build_and_record", |b| {
        b.iter(|| {
            let mut builder = OutputBuilder::new(&config.node, 1, fs, static_force, 0);
            for chunk in &chunks {
                let messages = builder.build(chunk, &[]);
                let mut write = |topic, message: &dyn Fn(&mut Vec<u8>)| {
                    log_time += 1000;
                    payload.clear();
                    message(&mut payload);
                    bag.write(topic, log_time, log_time, &payload).unwrap();
                };
                for m in &messages.signals {
                    write(signals, &|out| m.write_cdr(out));
                }
                for (a, f) in messages.imu.iter().zip(&messages.contact_force) {
                    write(imu, &|out| a.write_cdr(out));
                    write(force, &|out| f.write_cdr(out));
                }
            }
        })
    });
    bag.finish().unwrap();
    std::fs::remove_dir_all(&directory).unwrap();

    let input: Vec<f64> = chunks.iter().flat_map(|c| c.force.clone()).collect();
    let factor = (fs / config.node.imu.rate).round() as usize;
    let mut output = Vec::with_capacity(input.len() / factor + 1);
    let mut filter = Decimator::new(factor, config.node.imu.passband, static_force);
    c.bench_function("anti_alias_fir_one_second", |b| {
        b.iter(|| {
            output.clear();
            filter.process(&input, &mut output);
        })
    });

    let message = OutputBuilder::new(&config.node, 1, fs, static_force, 0)
        .build(&chunks[0], &[])
        .signals
        .remove(0);
    assert_eq!(
        message.contact_force.len(),
        config.node.signal_max_samples as usize
    );
    c.bench_function("signals_cdr_500_samples_serde", |b| {
        b.iter(|| to_cdr::<SignalChunk>(&message))
    });
    c.bench_function("signals_cdr_500_samples_own", |b| b.iter(|| message.cdr()));
}

criterion_group!(name = g; config = Criterion::default().sample_size(20); targets = benches);
criterion_main!(g);
