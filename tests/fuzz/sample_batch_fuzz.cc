// A whole SampleBatch from the wire: arbitrary bytes parsed as the proto, converted to domain
// samples, through the ingest policy into a real store (SQLite on a temporary file). Invariants:
// every sample is either kept or rejected, once; each rejection names its sample and field in
// valid UTF-8; every kept sample is committed (inserted or a true duplicate of one already
// stored), so valid samples next to invalid ones are never lost.
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>

#include "server/core/printable.h"
#include "server/ingest/ingest_policy.h"
#include "server/wire/sample_convert.h"
#include "storage/store.h"
#include "tests/fuzz/fuzz_check.h"
#include "uwb/v1/ingest.pb.h"

namespace {

constexpr int64_t kNowNs = 1'767'225'600'000'000'000;  // 2026-01-01T00:00:00Z

struct Fixture {
  Fixture() {
    char dir_template[] = "/tmp/uwb-fuzz-XXXXXX";
    dir = mkdtemp(dir_template);
    uwb::storage::StoreOptions options;
    options.path = dir + "/uwb.db";
    options.durability = uwb::storage::Durability::kNormal;
    options.now_ns = [] { return kNowNs; };
    auto opened = uwb::storage::Store::Open(options);
    FUZZ_CHECK(opened.ok(), "store: %s", opened.status().ToString().c_str());
    store = std::move(*opened);
    uwb::ingest::PolicyOptions policy_options;
    policy_options.max_samples_per_batch = 1000;
    policy = std::make_unique<uwb::ingest::IngestPolicy>(store->fleet(), policy_options,
                                                         [] { return kNowNs; });
  }
  std::string dir;
  std::unique_ptr<uwb::storage::Store> store;
  std::unique_ptr<uwb::ingest::IngestPolicy> policy;
};

Fixture& Shared() {
  static Fixture* fixture = new Fixture();  // one store for the run; SQLite files are slow
  return *fixture;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  uwb::v1::SampleBatch batch;
  if (!batch.ParseFromArray(data, static_cast<int>(size))) return 0;
  Fixture& f = Shared();
  const absl::Status checked =
      f.policy->CheckBatch(batch.gateway_id(), batch.batch_seq(), batch.samples_size());
  if (!checked.ok()) {
    FUZZ_CHECK(uwb::IsValidUtf8(std::string(checked.message())), "batch error not UTF-8");
    return 0;
  }
  std::vector<uwb::RangingSample> samples;
  for (const uwb::v1::Sample& s : batch.samples()) {
    samples.push_back(uwb::wire::SampleFromProto(s, batch.gateway_id()));
  }
  const size_t total = samples.size();
  uwb::ingest::PreparedBatch prepared =
      f.policy->Prepare(batch.gateway_id(), std::move(samples), {"fuzz", ""});
  std::set<uint32_t> rejected;
  for (const uwb::ingest::Rejection& r : prepared.rejections) {
    FUZZ_CHECK(r.index < total, "rejection index %u of %zu", r.index, total);
    FUZZ_CHECK(rejected.insert(r.index).second, "sample %u rejected twice", r.index);
    FUZZ_CHECK(!r.field.empty() && uwb::IsValidUtf8(r.field), "field");
    FUZZ_CHECK(!r.reason.empty() && uwb::IsValidUtf8(r.reason), "reason not UTF-8");
  }
  const size_t kept = prepared.valid.samples.size();
  FUZZ_CHECK(kept + rejected.size() == total, "%zu kept + %zu rejected != %zu", kept,
             rejected.size(), total);
  if (kept == 0) return 0;
  absl::StatusOr<uwb::storage::IngestResult> result = f.store->Write(std::move(prepared.valid));
  FUZZ_CHECK(result.ok(), "a policy-approved batch failed to commit: %s",
             result.status().ToString().c_str());
  FUZZ_CHECK(result->inserted + result->duplicates == static_cast<int64_t>(kept),
             "%lld inserted + %lld duplicates != %zu kept",
             static_cast<long long>(result->inserted), static_cast<long long>(result->duplicates),
             kept);
  return 0;
}
