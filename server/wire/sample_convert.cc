#include "server/wire/sample_convert.h"

namespace uwb::wire {
RangingSample SampleFromProto(const v1::Sample& p, const std::string& gateway) {
  RangingSample s;
  s.initiator = p.initiator();
  s.responder = p.responder();
  s.timestamps = {p.poll_tx(), p.poll_rx(), p.resp_tx(), p.resp_rx(), p.final_tx(), p.final_rx()};
  if (p.time_ns() != 0) s.time_ns = p.time_ns();
  s.gateway = gateway;
  if (p.seq() != 0) s.seq = p.seq();
  if (p.has_rx_power_dbm()) s.rx_power_dbm = p.rx_power_dbm();
  return s;
}

void SampleToProto(const RangingSample& s, v1::Sample* p) {
  p->set_initiator(s.initiator);
  p->set_responder(s.responder);
  p->set_poll_tx(s.timestamps.poll_tx);
  p->set_poll_rx(s.timestamps.poll_rx);
  p->set_resp_tx(s.timestamps.resp_tx);
  p->set_resp_rx(s.timestamps.resp_rx);
  p->set_final_tx(s.timestamps.final_tx);
  p->set_final_rx(s.timestamps.final_rx);
  p->set_time_ns(s.time_ns.value_or(0));
  p->set_seq(s.seq.value_or(0));
  if (s.rx_power_dbm) p->set_rx_power_dbm(*s.rx_power_dbm);
}

}  // namespace uwb::wire
