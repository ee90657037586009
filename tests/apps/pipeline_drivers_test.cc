// The real-time pipeline with what `pi2rh fly` runs in its threads, over loopback sockets (no
// privileges needed): the Vicon receiver fed by a sender thread of this test, the CPU optimizer
// with two workers, the CRTP encoder and the simulated link to a vehicle endpoint served by another
// thread of this test, which loses acks so that sends retry and commands queue behind them (the
// radio's skip-to-newest over a real link). Checked from the vehicle's side: the packets it got,
// resends aside, decode to the written commands in order, and written + skipped = decided. Also
// the ThreadSanitizer stage's end-to-end case (tools/run_tests.sh): every thread and channel of a
// flight, the optimizer's worker pool included. No assertion on how fast anything ran.
#include <atomic>
#include <cmath>
#include <cstring>
#include <span>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "apps/crtp_encoder.h"
#include "apps/pipeline.h"
#include "control/cpu_optimizer.h"
#include "drivers/crtp.h"
#include "drivers/sim_link.h"
#include "drivers/vicon_receiver.h"
#include "drivers/vicon_sender.h"
#include "models/analytic_model.h"
#include "rt/periodic_timer.h"
#include "tests/apps/loopback_drivers.h"
#include "tests/apps/pipeline_fakes.h"

using namespace pi2rh;
using namespace pi2rh::flight;

TEST_CASE("a flight over the real drivers on loopback: the vehicle gets the written commands") {
  PipelineConfig cfg;
  cfg.task = load_task("configs/tasks/paper.yaml");
  for (ThreadRtConfig* t : {&cfg.rx_thread, &cfg.estimator_thread, &cfg.optimizer_thread,
                            &cfg.worker_threads, &cfg.commander_thread, &cfg.radio_thread}) {
    t->fifo_priority = 0;  // behaviour, not timing: unprivileged and shared
  }
  // 30 % of acks lost: resends of 10 ms each, so commands queue up.
  test::LoopbackDrivers io(0.3, 7);
  ViconReceiver& receiver = io.receiver;
  SimVehicleLink& vehicle = io.vehicle;
  SimLink& link = io.link;
  std::atomic<bool> stop{false};
  std::thread stream = io.stream_pose(stop);
  std::vector<VehicleRx> got;  // the vehicle thread's until joined
  got.reserve(1 << 14);
  std::thread vehicle_thread([&] {
    VehicleRx rx;
    while (!stop.load()) {
      if (vehicle.receive(rx, 20 * kNsPerMs) == Status::kOk && !rx.duplicate) got.push_back(rx);
    }
    while (vehicle.receive(rx, 0) == Status::kOk) {
      if (!rx.duplicate) got.push_back(rx);
    }
  });

  WorkerRtSetup workers(cfg.worker_threads);
  OptimizerConfig oc;
  oc.rollouts = 64;
  oc.threads = 2;
  oc.worker_init = workers.hook();
  std::string err;
  auto optimizer = make_cpu_optimizer(oc, AnalyticModel{cfg.model_params}, cfg.task, &err);
  REQUIRE_MESSAGE(optimizer, err);
  InterimCommandPolicy policy{InterimPolicyConfig{}};
  const crtp::ThrustScale scale;
  CrtpCommandEncoder encoder(crtp::RateSetpointFormat::kManual, scale);
  test::CollectingSink sink;
  Pipeline::Parts parts;
  parts.mocap = &receiver;
  parts.link = &link;
  parts.optimizer = optimizer.get();
  parts.policy = &policy;
  parts.encoder = &encoder;
  parts.sink = &sink;
  parts.workers = &workers;
  PipelineReport r;
  {
    Pipeline p(cfg, parts);
    p.start();
    test::sleep_until(rt::monotonic_now_ns() + 300 * kNsPerMs);
    p.set_phase(Phase::kFlying);
    test::sleep_until(rt::monotonic_now_ns() + 1000 * kNsPerMs);
    p.set_phase(Phase::kStopping);
    test::sleep_until(rt::monotonic_now_ns() + 300 * kNsPerMs);
    p.stop();
    r = p.report();
  }
  test::sleep_until(rt::monotonic_now_ns() + 50 * kNsPerMs);  // the last datagrams land
  stop.store(true);
  stream.join();
  vehicle_thread.join();

  MESSAGE(r.sends << " sends, " << r.acks << " acked, " << link.stats().retries << " retries, "
                  << r.radio_skipped << " skipped");
  CHECK(r.rx_ok > 50);
  CHECK(r.plan_outcomes[static_cast<size_t>(PlanOutcome::kPlanned)] > 10);
  CHECK(r.command_sources[static_cast<size_t>(CommandSource::kStop)] > 0);
  CHECK(r.encode_errors == 0);
  CHECK(r.send_errors == 0);
  CHECK(r.overflows.total() == 0);
  CHECK(link.stats().retries > 0);  // acks were lost: sends retried (P(none) ~ 0.7^150)
  // Every decided command has its radio record; written + skipped = decided.
  REQUIRE(sink.radio.size() == sink.commands.size());
  CHECK(r.sends + r.radio_skipped == sink.commands.size());
  std::vector<const RadioRecord*> written;
  for (const RadioRecord& w : sink.radio) {
    if (!w.skipped) written.push_back(&w);
  }
  // No uplink loss: the vehicle got each written packet once (resends flagged as duplicates),
  // in order; each decodes to its decided command (manual setpoint: rates as float degrees,
  // thrust rounded to a unit of full_scale / 65535) or is the notify-setpoint-stop.
  REQUIRE(got.size() == written.size());
  const double unit_n = scale.full_scale_n() / 65535.0;
  std::size_t bad = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const CommandMsg& m = written[i]->cmd;
    if (m.kind == CommandKind::kStop) {
      // The vehicle clears the link bits (bits 3..2, the link's sequence number).
      const CrtpPacket want = crtp::notify_setpoint_stop();
      const CrtpPacket& g = got[i].packet;
      bad += (g.header & 0xF3) != (want.header & 0xF3) || g.size != want.size ||
                     std::memcmp(g.data, want.data, want.size) != 0
                 ? 1
                 : 0;
      continue;
    }
    Control u;
    if (crtp::decode_rate_setpoint(got[i].packet, crtp::RateSetpointFormat::kManual, scale, u) !=
        Status::kOk) {
      ++bad;
      continue;
    }
    // Rates: rad -> float deg -> rad, a few float ulps; thrust: half a unit plus rounding.
    for (int c = 0; c < 3; ++c) bad += std::abs(u[c] - m.u[c]) > 1e-5f * (1.0f + std::abs(m.u[c]));
    bad += std::abs(u[kThrust] - m.u[kThrust]) > 0.5 * unit_n + 1e-7 ? 1 : 0;
  }
  CHECK(bad == 0);
  CHECK(written.back()->cmd.kind == CommandKind::kStop);
}
