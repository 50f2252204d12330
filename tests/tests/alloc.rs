//! Zero heap allocations per cycle: the pure per-sample code, and the
//! iceoryx2 port calls the process loops make, under the processes' own
//! counting allocator.

use std::sync::Mutex;

use iceoryx2::service::port_factory::PortFactory as _;
use rrr_common::alloc;
use rrr_common::msg::{EncoderMsg, PlantTelemetry};
use rrr_common::transport::{self, Names, Services};
use rrr_lab::ClosedLoop;
use rrr_tests::default_config;

#[global_allocator]
static GLOBAL: alloc::CountingAllocator = alloc::CountingAllocator;

/// The counters are global: one armed test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

#[test]
fn the_counter_sees_an_allocation() {
    let _g = SERIAL.lock().unwrap();
    alloc::arm();
    let before = alloc::count();
    drop(std::hint::black_box(vec![1u8; 4096]));
    let after = alloc::count();
    alloc::disarm();
    assert_eq!(after - before, 1);
}

/// The plant and the controller with every registered law, through a whole
/// run with a lost sample every 50.
#[test]
fn plant_and_controller_steps_allocate_nothing() {
    let _g = SERIAL.lock().unwrap();
    for law in rrr_controller::laws::LAWS {
        let mut cfg = default_config();
        cfg.controller.law = law.name.into();
        let mut lp = ClosedLoop::new(&cfg).unwrap();
        lp.tick();
        alloc::arm();
        let (heap, pooled) = (alloc::count(), alloc::pooled());
        let mut checksum = 0.0;
        for k in 1..cfg.samples() {
            checksum += if k % 50 == 0 {
                let k = lp.plant.k();
                let c = lp.controller.step_without_sample(k);
                lp.plant.step(&c.signals.tau);
                c.signals.tau[0]
            } else {
                lp.tick().tau_applied[0]
            };
        }
        let (heap, pooled) = (alloc::count() - heap, alloc::pooled() - pooled);
        alloc::disarm();
        assert!(checksum.is_finite(), "{}", law.name);
        assert_eq!(
            heap,
            0,
            "{}: {heap} heap allocations in {} cycles",
            law.name,
            cfg.samples() - 1
        );
        assert_eq!(
            pooled, 0,
            "{}: the pure computation needs no pool either",
            law.name
        );
    }
}

#[test]
fn iceoryx2_send_notify_and_receive_touch_no_heap() {
    let _g = SERIAL.lock().unwrap();
    let names = Names::new(&format!("rrr-test-alloc-{}", std::process::id()));
    let node = transport::node(&names, "probe").unwrap();
    let s = Services::open(&node, &names, 64).unwrap();
    let publisher = transport::publisher(&s.encoder, "encoder").unwrap();
    let subscriber = transport::subscriber(&s.encoder, "encoder", 16).unwrap();
    let tel_pub = transport::publisher(&s.telemetry_plant, "telemetry").unwrap();
    let tel_sub = transport::subscriber(&s.telemetry_plant, "telemetry", 64).unwrap();
    let notifier = transport::notifier(&s.encoder_event, "event").unwrap();
    let listener = transport::listener(&s.encoder_event, "event").unwrap();
    let cycle = |k: u64| {
        assert!(transport::send(
            &publisher,
            EncoderMsg {
                k,
                ..Default::default()
            }
        ));
        notifier.notify().unwrap();
        let _ = listener.try_wait(|_| {});
        let mut got = 0;
        while let Ok(Some(m)) = subscriber.receive() {
            assert_eq!(m.payload().k, k);
            got += 1;
        }
        assert!(transport::send(
            &tel_pub,
            PlantTelemetry {
                k,
                ..Default::default()
            }
        ));
        while let Ok(Some(_)) = tel_sub.receive() {}
        assert_eq!(s.encoder.dynamic_config().number_of_subscribers(), 1);
        got
    };
    cycle(0);
    alloc::arm();
    let (heap, pooled) = (alloc::count(), alloc::pooled());
    let mut received = 0;
    for k in 1..2000 {
        received += cycle(k);
    }
    let (heap, pooled) = (alloc::count() - heap, alloc::pooled() - pooled);
    alloc::disarm();
    assert_eq!(received, 1999);
    assert_eq!(heap, 0, "{heap} heap allocations in 1999 cycles");
    // iceoryx2 0.10 takes one small Rc per loan: two sends per cycle.
    assert_eq!(pooled, 2 * 1999, "pool use per cycle changed: {pooled}");
}
