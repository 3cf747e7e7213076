#include "core/domain.hpp"

#include <sched.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numeric>
#include <stdexcept>
#include <thread>

#include "core/errors.hpp"

namespace granpack {

namespace {

// Message tags: each kind of exchange has its own, so that a late message of one kind
// can never be taken for another.
constexpr int kSizeTag = 1, kDataTag = 2, kGhostUpdateTag = 3, kSparseTag = 4;  // 4 and 5

template <class T>
T allreduce(MPI_Comm comm, T local, MPI_Datatype type, MPI_Op op) {
  T r{};
  MPI_Allreduce(&local, &r, 1, type, op, comm);
  return r;
}

void check_whole_records(size_t bytes, size_t record, const char* what) {
  if (record == 0 ? bytes != 0 : bytes % record != 0)
    throw std::logic_error(std::string(what) +
                           ": a message does not hold whole particle records (the ranks "
                           "disagree on the particle fields)");
}

void append_records(ParticleStore& p, const std::vector<std::byte>& in, FieldMask roles, const char* what) {
  check_whole_records(in.size(), p.record_bytes(roles), what);
  for (const std::byte* c = in.data(); c < in.data() + in.size();) p.append_record(c, roles);
}

// The cores this process may run on.
int usable_cores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) != 0) return static_cast<int>(std::thread::hardware_concurrency());
  return CPU_COUNT(&set);
}

}  // namespace

void prefer_eager_shared_memory() {
  for (const char* component : {"vader", "sm"}) {  // Open MPI 4's name and 5's
    const std::string prefix = std::string("OMPI_MCA_btl_") + component + "_";
    setenv((prefix + "eager_limit").c_str(), "32768", 0);
    setenv((prefix + "single_copy_mechanism").c_str(), "none", 0);
  }
}

SlabCut cut_slabs(const std::vector<int64_t>& cost_per_bin, double zlo, double zhi, int parts) {
  SlabCut cut;
  cut.bounds.assign(static_cast<size_t>(std::max(parts - 1, 0)), INFINITY);
  const size_t bins = cost_per_bin.size();
  std::vector<int64_t> cum(bins + 1, 0);  // cum[e]: cost below edge e
  std::partial_sum(cost_per_bin.begin(), cost_per_bin.end(), cum.begin() + 1);
  const int64_t total = cum[bins];
  if (total == 0 || parts <= 1) return cut;
  const double width = (zhi - zlo) / static_cast<double>(bins);
  std::vector<size_t> edge(static_cast<size_t>(parts) + 1, 0);
  edge[static_cast<size_t>(parts)] = bins;
  for (int r = 1; r < parts; ++r) {
    const double target = static_cast<double>(total) * r / parts;
    // First edge at or above the target share, or the one below when that is closer.
    size_t e = static_cast<size_t>(std::lower_bound(cum.begin(), cum.end(), static_cast<int64_t>(std::ceil(target))) -
                                   cum.begin());
    e = std::min(e, bins);
    if (e > 0 && target - static_cast<double>(cum[e - 1]) < static_cast<double>(cum[e]) - target) --e;
    edge[r] = std::max(e, edge[r - 1]);
    cut.bounds[r - 1] = edge[r] == bins ? INFINITY : zlo + width * static_cast<double>(edge[r]);
  }
  int64_t largest = 0;
  for (int r = 0; r < parts; ++r) largest = std::max(largest, cum[edge[r + 1]] - cum[edge[r]]);
  cut.imbalance = static_cast<double>(largest) / (static_cast<double>(total) / parts);
  return cut;
}

namespace {
// Combines StepAgreements; MPI's buffers need not be aligned for the 128-bit sum, so the
// records are copied out and back.
void combine_agreements(void* in, void* inout, int* len, MPI_Datatype*) {
  for (int k = 0; k < *len; ++k) {
    StepAgreement a, b;
    std::memcpy(&a, static_cast<std::byte*>(in) + k * sizeof(StepAgreement), sizeof a);
    std::memcpy(&b, static_cast<std::byte*>(inout) + k * sizeof(StepAgreement), sizeof b);
    b.max_overlap = std::max(a.max_overlap, b.max_overlap);
    b.unsound = std::max(a.unsound, b.unsound);
    b.moves.join(a.moves);   // minima and maxima: any order of the ranks gives the same bits
    b.kinetic += a.kinetic;  // exact: any order of the ranks gives the same bits
    b.mobile += a.mobile;
    std::memcpy(static_cast<std::byte*>(inout) + k * sizeof(StepAgreement), &b, sizeof b);
  }
}
}  // namespace

Domain::Domain(MPI_Comm comm, StepExchange exchange, BalanceCheck balance_check)
    : comm_(comm), balance_check_(balance_check) {
  int init = 0;
  MPI_Initialized(&init);
  if (!init) return;  // not under MPI: one rank
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  MPI_Comm node;
  MPI_Comm_split_type(comm_, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node);
  MPI_Comm_size(node, &ranks_on_node_);
  MPI_Comm_free(&node);
  MPI_Type_contiguous(static_cast<int>(sizeof(StepAgreement)), MPI_BYTE, &agreement_type_);
  MPI_Type_commit(&agreement_type_);
  MPI_Op_create(combine_agreements, /*commute=*/1, &agreement_op_);
  if (size_ > 1 && ranks_on_node_ == size_ && exchange == StepExchange::kSharedWhereOneMachine)
    mailbox_ = std::make_unique<NodeMailbox>(comm_, sizeof(StepAgreement), ranks_on_node_ <= usable_cores());
}

Domain::~Domain() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (finalized) return;
  mailbox_.reset();
  if (agreement_op_ != MPI_OP_NULL) MPI_Op_free(&agreement_op_);
  if (agreement_type_ != MPI_DATATYPE_NULL) MPI_Type_free(&agreement_type_);
}

void Domain::agree(StepAgreement& a) const {
  if (!parallel()) return;
  if (!mailbox_) {
    MPI_Allreduce(MPI_IN_PLACE, &a, 1, agreement_type_, agreement_op_, comm_);
    return;
  }
  agreements_.resize(static_cast<size_t>(size_));
  mailbox_->all_gather(&a, agreements_.data());
  // In rank order on every rank, from rank 0's: the same bits everywhere (and the same as
  // the reduction's: maxima and exact sums do not depend on the order).
  int one = 1;
  a = agreements_[0];
  for (size_t r = 1; r < agreements_.size(); ++r) combine_agreements(&agreements_[r], &a, &one, nullptr);
}

bool Domain::any(bool local) const {
  return parallel() ? allreduce(comm_, local ? 1 : 0, MPI_INT, MPI_MAX) != 0 : local;
}
double Domain::max(double local) const { return parallel() ? allreduce(comm_, local, MPI_DOUBLE, MPI_MAX) : local; }
void Domain::max(double* values, int n) const {
  if (parallel()) MPI_Allreduce(MPI_IN_PLACE, values, n, MPI_DOUBLE, MPI_MAX, comm_);
}
void Domain::sum(double* values, int n) const {
  if (parallel()) MPI_Allreduce(MPI_IN_PLACE, values, n, MPI_DOUBLE, MPI_SUM, comm_);
}
int64_t Domain::sum(int64_t local) const { return parallel() ? allreduce(comm_, local, MPI_INT64_T, MPI_SUM) : local; }
int64_t Domain::max_int(int64_t local) const {
  return parallel() ? allreduce(comm_, local, MPI_INT64_T, MPI_MAX) : local;
}
double Domain::sum(double local) const { return parallel() ? allreduce(comm_, local, MPI_DOUBLE, MPI_SUM) : local; }
ExactSum Domain::sum(const ExactSum& local) const {
  if (!parallel()) return local;
  std::vector<ExactSum> all(size_);
  MPI_Allgather(&local, sizeof(ExactSum), MPI_BYTE, all.data(), sizeof(ExactSum), MPI_BYTE, comm_);
  ExactSum total;
  for (const auto& s : all) total += s;  // exact: any order gives the same bits
  return total;
}

MoveBounds Domain::join(const MoveBounds& b) const {
  if (!parallel()) return b;
  // Minima as the maxima of their negatives.
  const MoveBox& w = b.wide;
  double v[15] = {-b.lo.x, -b.lo.y,  -b.lo.z, b.hi.x,   b.hi.y,
                  b.hi.z,  b.max_d2, -w.lo.x, -w.lo.y,  -w.lo.z,
                  w.hi.x,  w.hi.y,   w.hi.z,  w.max_d2, b.unknown ? 1.0 : 0.0};
  max(v, 15);
  MoveBounds all;
  all.lo = {-v[0], -v[1], -v[2]};
  all.hi = {v[3], v[4], v[5]};
  all.max_d2 = v[6];
  all.wide.lo = {-v[7], -v[8], -v[9]};
  all.wide.hi = {v[10], v[11], v[12]};
  all.wide.max_d2 = v[13];
  all.unknown = v[14] != 0.0;
  return all;
}

Domain::Bytes Domain::exchange_sparse(const std::vector<Bytes>& out) const {
  // The NBX algorithm (Hoefler, Siebert, Lumsdaine 2010): synchronous sends to the ranks
  // that get something; receive whatever arrives; once this rank's sends are all taken,
  // join a non-blocking barrier; when the barrier completes, every message has been
  // received. Costs grow with the messages, not with the rank count. Consecutive rounds
  // use alternate tags: a rank can be one round ahead, never two.
  const int tag = kSparseTag + static_cast<int>(sparse_round_++ % 2);
  std::vector<MPI_Request> sends;
  for (int r = 0; r < size_; ++r)
    if (!out[r].empty()) {
      sends.emplace_back();
      MPI_Issend(out[r].data(), static_cast<int>(out[r].size()), MPI_BYTE, r, tag, comm_, &sends.back());
    }
  std::vector<std::pair<int, Bytes>> received;
  MPI_Request barrier = MPI_REQUEST_NULL;
  bool in_barrier = false;
  for (;;) {
    int arrived = 0;
    MPI_Status st;
    MPI_Iprobe(MPI_ANY_SOURCE, tag, comm_, &arrived, &st);
    if (arrived) {
      int n = 0;
      MPI_Get_count(&st, MPI_BYTE, &n);
      received.emplace_back(st.MPI_SOURCE, Bytes(static_cast<size_t>(n)));
      MPI_Recv(received.back().second.data(), n, MPI_BYTE, st.MPI_SOURCE, tag, comm_, MPI_STATUS_IGNORE);
    }
    if (!in_barrier) {
      int sent = 0;
      MPI_Testall(static_cast<int>(sends.size()), sends.data(), &sent, MPI_STATUSES_IGNORE);
      if (sent) MPI_Ibarrier(comm_, &barrier), in_barrier = true;
    } else {
      int done = 0;
      MPI_Test(&barrier, &done, MPI_STATUS_IGNORE);
      if (done) break;
    }
  }
  // In source order, whatever the order of arrival: the same run builds the same store.
  std::sort(received.begin(), received.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  Bytes all;
  for (const auto& [source, bytes] : received) all.insert(all.end(), bytes.begin(), bytes.end());
  return all;
}

std::vector<Domain::Bytes> Domain::exchange_with_partners(const std::vector<Bytes>& out) const {
  const size_t n = partners_.size();
  std::vector<uint64_t> out_sizes(n), in_sizes(n);
  std::vector<MPI_Request> req;
  req.reserve(2 * n);
  for (size_t k = 0; k < n; ++k) {
    out_sizes[k] = out[k].size();
    req.emplace_back();
    MPI_Irecv(&in_sizes[k], 1, MPI_UINT64_T, partners_[k], kSizeTag, comm_, &req.back());
    req.emplace_back();
    MPI_Isend(&out_sizes[k], 1, MPI_UINT64_T, partners_[k], kSizeTag, comm_, &req.back());
  }
  MPI_Waitall(static_cast<int>(req.size()), req.data(), MPI_STATUSES_IGNORE);
  req.clear();
  std::vector<Bytes> in(n);
  for (size_t k = 0; k < n; ++k) {
    in[k].resize(in_sizes[k]);
    if (in_sizes[k] > 0) {
      req.emplace_back();
      MPI_Irecv(in[k].data(), static_cast<int>(in_sizes[k]), MPI_BYTE, partners_[k], kDataTag, comm_, &req.back());
    }
    if (!out[k].empty()) {
      req.emplace_back();
      MPI_Isend(out[k].data(), static_cast<int>(out[k].size()), MPI_BYTE, partners_[k], kDataTag, comm_, &req.back());
    }
  }
  MPI_Waitall(static_cast<int>(req.size()), req.data(), MPI_STATUSES_IGNORE);
  return in;
}

void Domain::balance(const ParticleStore& owned, const std::vector<int64_t>& cost) {
  if (!parallel()) return;
  // The global z range, then a histogram of cost over it, summed over the ranks (exact
  // integers: every rank computes the same boundaries). Its size grows with the rank count
  // so that a slab still spans many bins; 1,024 at least (a 1,000-sphere pour on 2 ranks
  // rebuilds every 128 steps, and its 4,096 bins of cost and count made the balance 29 us
  // of a rebuild's some 150).
  double range[2] = {-INFINITY, -INFINITY};  // -zmin, zmax
  for (const Vec3& x : owned.position) range[0] = std::max(range[0], -x.z), range[1] = std::max(range[1], x.z);
  max(range, 2);
  const double zlo = -range[0], zhi = range[1];
  if (!(zhi >= zlo)) {  // no particles anywhere
    bounds_.assign(size_ - 1, INFINITY);
    imbalance_ = particle_imbalance_ = 1.0;
    return;
  }
  const size_t bins = std::max<size_t>(1024, 16 * static_cast<size_t>(size_));
  const double width = zhi > zlo ? (zhi - zlo) / static_cast<double>(bins) : 1.0;
  std::vector<int64_t> hist(2 * bins, 0);  // cost per bin, then particles per bin
  for (size_t k = 0; k < owned.size(); ++k) {
    const auto b = std::min(bins - 1, static_cast<size_t>(std::max(0.0, (owned.position[k].z - zlo) / width)));
    hist[b] += cost[k];
    hist[bins + b] += 1;
  }
  MPI_Allreduce(MPI_IN_PLACE, hist.data(), static_cast<int>(hist.size()), MPI_INT64_T, MPI_SUM, comm_);
  const SlabCut cut = cut_slabs({hist.begin(), hist.begin() + bins}, zlo, zlo + width * bins, size_);
  bounds_ = cut.bounds;
  imbalance_ = cut.imbalance;
  // Particles per rank under the new bounds (by bin, as the cut was made).
  std::vector<int64_t> per(size_, 0);
  int64_t total = 0;
  for (size_t b = 0; b < bins; ++b) {
    per[owner_of(zlo + width * (static_cast<double>(b) + 0.5))] += hist[bins + b];
    total += hist[bins + b];
  }
  particle_imbalance_ =
      static_cast<double>(*std::max_element(per.begin(), per.end())) / (static_cast<double>(total) / size_);
}

int Domain::owner_of(double z) const {
  return static_cast<int>(std::upper_bound(bounds_.begin(), bounds_.end(), z) - bounds_.begin());
}

double Domain::slab_lo(int r) const { return r == 0 ? -INFINITY : bounds_[r - 1]; }
double Domain::slab_hi(int r) const { return r == size_ - 1 ? INFINITY : bounds_[r]; }

void Domain::migrate(ParticleStore& p, std::vector<PairHistory>& history, FieldMask fields) const {
  if (!parallel()) return;
  // After a balance a particle may belong to any rank: a sparse exchange with the ranks
  // that get something (usually the neighbours).
  std::vector<Bytes> out(size_);
  std::vector<uint8_t> keep(p.size(), 1);
  for (size_t k = 0; k < p.size(); ++k) {
    const int r = owner_of(p.position[k].z);
    if (r == rank_) continue;
    keep[k] = 0;
    p.pack_record(k, fields, out[r]);
  }
  p.filter(keep);
  append_records(p, exchange_sparse(out), fields, "migration");

  // Each touching pair's history to the new owners of its two particles (a rank knows
  // where both go: it held both, one of them as a ghost).
  std::vector<Bytes> hout(size_);
  for (const auto& h : history) {
    const int a = owner_of(h.zi), b = owner_of(h.zj);
    const auto* bytes = reinterpret_cast<const std::byte*>(&h);
    if (a != rank_) hout[a].insert(hout[a].end(), bytes, bytes + sizeof(PairHistory));
    if (b != rank_ && b != a) hout[b].insert(hout[b].end(), bytes, bytes + sizeof(PairHistory));
  }
  const Bytes hin = exchange_sparse(hout);
  const size_t before = history.size();
  history.resize(before + hin.size() / sizeof(PairHistory));
  if (!hin.empty()) std::memcpy(history.data() + before, hin.data(), hin.size());
}

void Domain::build_ghosts(ParticleStore& p, double cut) {
  partners_.clear();
  if (!parallel()) return;
  // Partners: the ranks whose slab is closer than the cut to this one (a symmetric rule,
  // so both sides know whom to expect; owned particles lie inside their slab).
  for (int r = 0; r < size_; ++r) {
    if (r == rank_) continue;
    const double gap = std::max({0.0, slab_lo(r) - slab_hi(rank_), slab_lo(rank_) - slab_hi(r)});
    if (gap < cut) partners_.push_back(r);
  }
  ghost_send_.assign(partners_.size(), {});
  std::vector<Bytes> out(partners_.size());
  for (size_t k = 0; k < p.size(); ++k) {
    const double z = p.position[k].z;
    for (size_t q = 0; q < partners_.size(); ++q)
      if (z >= slab_lo(partners_[q]) - cut && z < slab_hi(partners_[q]) + cut) {
        ghost_send_[q].push_back(static_cast<uint32_t>(k));
        p.pack_record(k, kGhostFields, out[q]);
      }
  }
  ghost_send_run_.assign(partners_.size(), 0);
  for (size_t q = 0; q < partners_.size(); ++q) {
    const std::vector<uint32_t>& ks = ghost_send_[q];
    // Ascending: its values span its size only where they are consecutive.
    ghost_send_run_[q] = ks.empty() || static_cast<size_t>(ks.back() - ks.front()) + 1 == ks.size();
  }
  const auto in = exchange_with_partners(out);
  const size_t record = p.record_bytes(kGhostFields);
  ghost_recv_.assign(partners_.size(), 0);
  for (size_t q = 0; q < partners_.size(); ++q) {
    append_records(p, in[q], kGhostFields, "ghosts");
    ghost_recv_[q] = record ? in[q].size() / record : 0;
  }
  if (mailbox_) {
    size_t largest = 0;
    for (const auto& ks : ghost_send_) largest = std::max(largest, ks.size());
    mailbox_->reserve_areas(largest * p.record_bytes(kMotion));
  }
}

void Domain::begin_ghost_update(const ParticleStore& p) {
  if (!parallel()) return;
  if (mailbox_) {
    // Posted to every partner, with nothing to send too (the mailbox's rule of rounds).
    // Copied in whole fields: the area's lines were last read by the partner's core, and
    // storing into them particle by particle waits on those lines one store at a time (13 %
    // of a pour's samples on 2 ranks against 3 % for a copy). A run of consecutive
    // particles (with one partner, the block near the face: put_near_faces_last) is copied
    // straight from the fields, others packed first.
    mailbox_->begin_round();
    update_out_.resize(1);
    for (size_t q = 0; q < partners_.size(); ++q) {
      const std::vector<uint32_t>& ks = ghost_send_[q];
      std::byte* area = mailbox_->area_to(partners_[q]);
      if (ghost_send_run_[q]) {
        p.copy_fields(ks.empty() ? 0 : ks.front(), ks.size(), kMotion, area);
      } else {
        update_out_[0].clear();
        p.pack_fields(ks, kMotion, update_out_[0]);
        if (!update_out_[0].empty()) std::memcpy(area, update_out_[0].data(), update_out_[0].size());
      }
      mailbox_->post(partners_[q]);
    }
    return;
  }
  const size_t record = p.record_bytes(kMotion);
  size_t incoming = 0;
  for (size_t n : ghost_recv_) incoming += n;
  update_in_.resize(incoming * record);
  update_out_.resize(partners_.size());
  update_requests_.clear();
  std::byte* at = update_in_.data();
  for (size_t q = 0; q < partners_.size(); ++q) {
    if (ghost_recv_[q] == 0) continue;  // the partner knows it has nothing to send
    update_requests_.emplace_back();
    MPI_Irecv(at, static_cast<int>(ghost_recv_[q] * record), MPI_BYTE, partners_[q], kGhostUpdateTag, comm_,
              &update_requests_.back());
    at += ghost_recv_[q] * record;
  }
  for (size_t q = 0; q < partners_.size(); ++q) {
    if (ghost_send_[q].empty()) continue;
    auto& out = update_out_[q];
    out.clear();
    p.pack_fields(ghost_send_[q], kMotion, out);
    update_requests_.emplace_back();
    MPI_Isend(out.data(), static_cast<int>(out.size()), MPI_BYTE, partners_[q], kGhostUpdateTag, comm_,
              &update_requests_.back());
  }
}

void Domain::progress_ghost_update() {
  if (update_requests_.empty()) return;
  int done = 0;
  MPI_Testall(static_cast<int>(update_requests_.size()), update_requests_.data(), &done, MPI_STATUSES_IGNORE);
}

void Domain::finish_ghost_update(ParticleStore& p, size_t n_owned) {
  if (!parallel()) return;
  size_t k = n_owned;
  if (mailbox_) {
    // Read in place from the partners' areas, in partner order, as the ghosts are stored.
    for (size_t q = 0; q < partners_.size(); ++q) {
      const std::byte* c = mailbox_->wait_from(partners_[q]);
      p.read_fields(k, ghost_recv_[q], c, kMotion);
      k += ghost_recv_[q];
    }
  } else {
    MPI_Waitall(static_cast<int>(update_requests_.size()), update_requests_.data(), MPI_STATUSES_IGNORE);
    update_requests_.clear();
    // The partners' messages in partner order, as the ghosts are stored.
    const std::byte* c = update_in_.data();
    for (size_t n : ghost_recv_) {
      p.read_fields(k, n, c, kMotion);
      k += n;
    }
  }
  if (k != p.size()) throw std::logic_error("ghost update: the ghosts do not match the messages");
}

ParticleStore Domain::gather_near(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const {
  Bytes mine;
  for (size_t k = 0; k < n_owned; ++k)
    if (p.position[k].z >= zlo && p.position[k].z < zhi) p.pack_record(k, kGhostFields, mine);
  ParticleStore out;
  if (p.has_frozen()) out.enable_frozen();  // the same record layout
  if (!parallel()) {
    append_records(out, mine, kGhostFields, "insertion");
    return out;
  }
  int n = static_cast<int>(mine.size());
  std::vector<int> counts(size_), displ(size_);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) displ[r] = total, total += counts[r];
  Bytes all(static_cast<size_t>(total));
  MPI_Allgatherv(mine.data(), n, MPI_BYTE, all.data(), counts.data(), displ.data(), MPI_BYTE, comm_);
  append_records(out, all, kGhostFields, "insertion");
  return out;
}

void Domain::broadcast(std::string& text) const {
  if (!parallel()) return;
  int64_t n = static_cast<int64_t>(text.size());
  MPI_Bcast(&n, 1, MPI_INT64_T, 0, comm_);
  text.resize(static_cast<size_t>(n));
  MPI_Bcast(text.data(), static_cast<int>(n), MPI_CHAR, 0, comm_);
}

bool Domain::broadcast(bool flag) const {
  if (!parallel()) return flag;
  int v = flag ? 1 : 0;
  MPI_Bcast(&v, 1, MPI_INT, 0, comm_);
  return v != 0;
}

std::vector<std::byte> Domain::gather_bytes_to_root(const Bytes& mine) const {
  int n = static_cast<int>(mine.size());
  std::vector<int> counts(size_), displ(size_);
  MPI_Gather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) displ[r] = total, total += counts[r];
  Bytes all(rank_ == 0 ? static_cast<size_t>(total) : 0);
  MPI_Gatherv(mine.data(), n, MPI_BYTE, all.data(), counts.data(), displ.data(), MPI_BYTE, 0, comm_);
  return all;
}

void Domain::on_root(const std::function<void()>& f) const {
  if (!parallel()) {
    f();
    return;
  }
  enum Kind : int { kOk, kRun, kInput, kInstability };
  int kind = kOk;
  std::string message;
  if (rank_ == 0) {
    try {
      f();
    } catch (const InputError& e) {
      kind = kInput, message = e.what();
    } catch (const InstabilityError& e) {
      kind = kInstability, message = e.what();
    } catch (const std::exception& e) {
      kind = kRun, message = e.what();
    } catch (...) {
      kind = kRun, message = "unknown failure on rank 0";
    }
  }
  MPI_Bcast(&kind, 1, MPI_INT, 0, comm_);
  if (kind == kOk) return;
  broadcast(message);
  if (kind == kInput) throw InputError(message);
  if (kind == kInstability) throw InstabilityError(message);
  throw RunError(message);
}

}  // namespace granpack
