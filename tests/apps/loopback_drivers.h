// The drivers `pi2rh fly` runs, wired to each other over loopback sockets for the pipeline tests:
// a Vicon receiver for object "cf1" from 127.0.0.1 with the sender that feeds it, and the
// simulated link with the vehicle endpoint it talks to. The tests serve the vehicle endpoint
// themselves (acks are sent as its receive() runs).
#pragma once

#include <atomic>
#include <cstdint>
#include <span>
#include <thread>

#include "drivers/sim_link.h"
#include "drivers/vicon_receiver.h"
#include "drivers/vicon_sender.h"
#include "rt/periodic_timer.h"

namespace pi2rh::test {

struct LoopbackDrivers {
  ViconReceiver receiver;
  ViconSender sender;
  SimVehicleLink vehicle;
  SimLink link;

  // ack_loss, seed: the vehicle endpoint's (SimVehicleLinkConfig).
  explicit LoopbackDrivers(double ack_loss = 0.0, std::uint64_t seed = 1) {
    ViconReceiverConfig rc;
    rc.bind_address = "127.0.0.1";
    rc.port = 0;
    rc.source_address = "127.0.0.1";
    rc.object_name = "cf1";
    receiver.open(rc);
    ViconSenderConfig sc;
    sc.destination_port = receiver.bound_port();
    sender.open(sc);
    SimVehicleLinkConfig vc;
    vc.port = 0;
    vc.ack_loss = ack_loss;
    vc.seed = seed;
    vehicle.open(vc);
    SimLinkConfig lc;
    lc.vehicle_port = vehicle.port();
    link.open(lc);
  }

  // A thread that streams "cf1" at the paper task's first waypoint at 100 Hz until stop is set.
  std::thread stream_pose(const std::atomic<bool>& stop) {
    return std::thread([this, &stop] {
      std::uint32_t frame = 0;
      rt::PeriodicTimer timer(10 * kNsPerMs);
      vicon::ViconObjectPose pose;
      pose.name = "cf1";
      pose.position_m[0] = -1.6;
      pose.position_m[1] = -1.2;
      pose.position_m[2] = 1.0;
      while (!stop.load()) {
        timer.wait();
        (void)sender.send(++frame, std::span(&pose, 1));
      }
    });
  }
};

}  // namespace pi2rh::test
