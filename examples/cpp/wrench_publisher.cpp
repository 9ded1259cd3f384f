// A C++ rig program: publishes a force/torque sensor's wrenches onto nullstiff/<rig>/wrench, where
// `acquire record --rig <rig>` records them as /wrench.
//
//   wrench_publisher <rig> [samples]
//
// The payload is nullstiff_WrenchSample from include/nullstiff/payloads.h (generated from the Rust
// types); the service is opened with exactly the settings of schemas::service::ServiceSettings for
// the wrench role, or iceoryx2 refuses to open the service the recorder created.

#include "iox/duration.hpp"
#include "iox2/node.hpp"
#include "iox2/sample_mut.hpp"
#include "iox2/service_name.hpp"
#include "iox2/service_type.hpp"

#include <nullstiff/payloads.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <utility>

// The Rust payload plus its iceoryx2 type name; no members are added, so the layout is the header's.
struct WrenchSample : nullstiff_WrenchSample {
    static constexpr const char* IOX2_TYPE_NAME = NULLSTIFF_WRENCHSAMPLE_TYPE_NAME;
};
static_assert(sizeof(WrenchSample) == sizeof(nullstiff_WrenchSample), "no members added");

// ServiceSettings::for_role(Role::Wrench): 2 s at 7 kHz plus 16 samples of margin.
constexpr std::uint64_t BUFFER_SAMPLES = 14016;
constexpr std::uint64_t BORROWED_SAMPLES = 4;
constexpr std::uint64_t MAX_PUBLISHERS = 2;
constexpr std::uint64_t MAX_SUBSCRIBERS = 4;
constexpr std::uint64_t MAX_NODES = 16;

// Stamps are ns since the Unix epoch on the rig's clock.
static auto now_ns() -> std::uint64_t {
    return static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
            .count());
}

auto main(int argc, char** argv) -> int {
    using namespace iox2;
    if (argc < 2) {
        std::cerr << "usage: wrench_publisher <rig> [samples]\n";
        return 2;
    }
    const std::string service_name = std::string("nullstiff/") + argv[1] + "/wrench";
    const long samples = argc > 2 ? std::atol(argv[2]) : 1000;

    auto node = NodeBuilder().create<ServiceType::Ipc>().expect("node");
    auto service = node.service_builder(ServiceName::create(service_name.c_str()).expect("valid service name"))
                       .publish_subscribe<WrenchSample>()
                       .enable_safe_overflow(false)
                       .subscriber_max_buffer_size(BUFFER_SAMPLES)
                       .subscriber_max_borrowed_samples(BORROWED_SAMPLES)
                       .history_size(0)
                       .max_publishers(MAX_PUBLISHERS)
                       .max_subscribers(MAX_SUBSCRIBERS)
                       .max_nodes(MAX_NODES)
                       .open_or_create()
                       .expect("open the wrench service with the Rust side's settings");
    // A full recorder loses the sample at once instead of stalling the sensor loop; `send` then
    // reports fewer recipients, which is counted below.
    auto publisher = service.publisher_builder()
                         .backpressure_strategy(BackpressureStrategy::DiscardData)
                         .create()
                         .expect("publisher");

    std::uint64_t undelivered = 0;
    for (long i = 0; i < samples; ++i) {
        WrenchSample w {};
        w.stamp_ns = now_ns();
        w.sequence = static_cast<std::uint64_t>(i); // +1 per sample: a jump is a lost sample
        w.force_n[2] = 5.0 + std::sin(0.01 * static_cast<double>(i));
        std::strncpy(reinterpret_cast<char*>(w.frame_id), "ft_sensor", sizeof(w.frame_id) - 1);

        auto sample = publisher.loan_uninit().expect("loan");
        auto initialized = sample.write_payload(std::move(w));
        auto recipients = send(std::move(initialized)).expect("send");
        if (recipients == 0) {
            ++undelivered;
        }
        node.wait(iox::units::Duration::fromMilliseconds(1)).expect("wait");
    }
    std::cout << samples << " wrenches published, " << undelivered << " reached no recorder\n";
    return undelivered == 0 ? 0 : 1;
}
