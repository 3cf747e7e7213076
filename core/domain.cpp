#include "core/domain.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace granpack {

namespace {


void put(std::vector<double>& b, const Vec3& v) {
  b.push_back(v.x);
  b.push_back(v.y);
  b.push_back(v.z);
}
Vec3 take(const double*& c) {
  const Vec3 v{c[0], c[1], c[2]};
  c += 3;
  return v;
}

void pack_ghost(const ParticleStore& p, size_t k, std::vector<double>& b) {
  b.push_back(static_cast<double>(p.id[k]));
  put(b, p.position[k]);
  put(b, p.velocity[k]);
  put(b, p.angular_velocity[k]);
  b.push_back(p.diameter[k]);
  b.push_back(p.mass[k]);
  b.push_back(p.is_frozen(k) ? 1.0 : 0.0);
}

void unpack_ghosts(const std::vector<double>& in, ParticleStore& p) {
  for (const double* c = in.data(); c < in.data() + in.size();) {
    ParticleStore::NewParticle n;
    n.id = static_cast<int64_t>(*c++);
    n.position = take(c);
    n.velocity = take(c);
    n.angular_velocity = take(c);
    n.diameter = *c++;
    n.mass = *c++;
    n.frozen = *c++ != 0.0;
    p.append(n);
  }
}

}  // namespace

Domain::Domain(MPI_Comm comm) : comm_(comm) {
  int init = 0;
  MPI_Initialized(&init);
  if (!init) return;  // not under MPI: one rank
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
}

namespace {
template <class T>
T allreduce(MPI_Comm comm, T local, MPI_Datatype type, MPI_Op op) {
  T r{};
  MPI_Allreduce(&local, &r, 1, type, op, comm);
  return r;
}
}  // namespace

bool Domain::any(bool local) const {
  return parallel() ? allreduce(comm_, local ? 1 : 0, MPI_INT, MPI_MAX) != 0 : local;
}
double Domain::max(double local) const { return parallel() ? allreduce(comm_, local, MPI_DOUBLE, MPI_MAX) : local; }
int64_t Domain::sum(int64_t local) const {
  return parallel() ? allreduce(comm_, local, MPI_INT64_T, MPI_SUM) : local;
}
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

std::vector<double> Domain::exchange(const std::vector<std::vector<double>>& out) const {
  std::vector<int> send_counts(size_), recv_counts(size_), sdispl(size_), rdispl(size_);
  std::vector<double> send;
  for (int r = 0; r < size_; ++r) {
    send_counts[r] = static_cast<int>(out[r].size());
    sdispl[r] = static_cast<int>(send.size());
    send.insert(send.end(), out[r].begin(), out[r].end());
  }
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) rdispl[r] = total, total += recv_counts[r];
  std::vector<double> recv(total);
  MPI_Alltoallv(send.data(), send_counts.data(), sdispl.data(), MPI_DOUBLE, recv.data(), recv_counts.data(),
                rdispl.data(), MPI_DOUBLE, comm_);
  return recv;
}

void Domain::balance(const ParticleStore& owned) {
  if (!parallel()) return;
  std::vector<double> z(owned.position.size());
  for (size_t k = 0; k < z.size(); ++k) z[k] = owned.position[k].z;
  int n = static_cast<int>(z.size());
  std::vector<int> counts(size_), displ(size_);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) displ[r] = total, total += counts[r];
  std::vector<double> all(total);
  MPI_Allgatherv(z.data(), n, MPI_DOUBLE, all.data(), counts.data(), displ.data(), MPI_DOUBLE, comm_);
  std::sort(all.begin(), all.end());
  bounds_.assign(size_ - 1, INFINITY);
  for (int r = 1; r < size_; ++r)
    if (total > 0) bounds_[r - 1] = all[std::min<size_t>(all.size() - 1, static_cast<size_t>(total) * r / size_)];
  // Particles per rank under the new bounds, for the imbalance figure.
  std::vector<int> per(size_, 0);
  for (double v : all) ++per[owner_of(v)];
  const double mean = static_cast<double>(total) / size_;
  imbalance_ = mean > 0 ? *std::max_element(per.begin(), per.end()) / mean : 1.0;
}

int Domain::owner_of(double z) const {
  return static_cast<int>(std::upper_bound(bounds_.begin(), bounds_.end(), z) - bounds_.begin());
}

void Domain::migrate(ParticleStore& p, std::vector<PairHistory>& history) const {
  if (!parallel()) return;
  std::vector<std::vector<double>> out(size_);
  std::vector<uint8_t> keep(p.size(), 1);
  for (size_t k = 0; k < p.size(); ++k) {
    const int r = owner_of(p.position[k].z);
    if (r == rank_) continue;
    keep[k] = 0;
    auto& b = out[r];
    b.push_back(static_cast<double>(p.id[k]));
    put(b, p.position[k]);
    put(b, p.velocity[k]);
    put(b, p.angular_velocity[k]);
    b.push_back(p.diameter[k]);
    b.push_back(p.mass[k]);
    put(b, p.force[k]);
    put(b, p.torque[k]);
    b.push_back(p.is_frozen(k) ? 1.0 : 0.0);
    put(b, p.has_wall_history() ? p.wall_shear_side[k] : Vec3{});
    put(b, p.has_wall_history() ? p.wall_shear_base[k] : Vec3{});
  }
  const bool walls = p.has_wall_history();
  p.filter(keep);
  const auto in = exchange(out);
  for (const double* c = in.data(); c < in.data() + in.size();) {
    ParticleStore::NewParticle n;
    n.id = static_cast<int64_t>(*c++);
    n.position = take(c);
    n.velocity = take(c);
    n.angular_velocity = take(c);
    n.diameter = *c++;
    n.mass = *c++;
    const Vec3 f = take(c), t = take(c);
    n.frozen = *c++ != 0.0;
    const Vec3 side = take(c), base = take(c);
    p.append(n);
    p.force.back() = f;
    p.torque.back() = t;
    if (walls) {
      p.wall_shear_side.back() = side;
      p.wall_shear_base.back() = base;
    }
  }

  // Pair history to the owners of both particles (after the move, by position: a rank
  // knows the new owner of any particle it holds, including ghosts it had).
  std::vector<std::vector<double>> hout(size_);
  // Every rank sends its touching pairs' history to all others (a simple, general rule;
  // only rebuilds pay for it): each keeps what concerns its particles.
  for (const auto& h : history)
    for (int r = 0; r < size_; ++r) {
      if (r == rank_) continue;
      auto& b = hout[r];
      b.push_back(static_cast<double>(h.i));
      b.push_back(static_cast<double>(h.j));
      put(b, h.shear);
    }
  const auto hin = exchange(hout);
  for (const double* c = hin.data(); c < hin.data() + hin.size();) {
    PairHistory h;
    h.i = static_cast<int64_t>(*c++);
    h.j = static_cast<int64_t>(*c++);
    h.shear = take(c);
    history.push_back(h);
  }
}

void Domain::build_ghosts(ParticleStore& p, double cut) {
  ghost_send_.assign(size_, {});
  if (!parallel()) return;
  std::vector<std::vector<double>> out(size_);
  const size_t n = p.size();
  for (size_t k = 0; k < n; ++k) {
    const double z = p.position[k].z;
    for (int r = 0; r < size_; ++r) {
      if (r == rank_) continue;
      const double lo = r == 0 ? -INFINITY : bounds_[r - 1];
      const double hi = r == size_ - 1 ? INFINITY : bounds_[r];
      if (z >= lo - cut && z < hi + cut) {
        ghost_send_[r].push_back(static_cast<uint32_t>(k));
        pack_ghost(p, k, out[r]);
      }
    }
  }
  const auto in = exchange(out);
  unpack_ghosts(in, p);
}

void Domain::update_ghosts(ParticleStore& p, size_t n_owned) const {
  if (!parallel()) return;
  std::vector<std::vector<double>> out(size_);
  for (int r = 0; r < size_; ++r)
    for (uint32_t k : ghost_send_[r]) {
      put(out[r], p.position[k]);
      put(out[r], p.velocity[k]);
      put(out[r], p.angular_velocity[k]);
    }
  const auto in = exchange(out);
  size_t k = n_owned;
  for (const double* c = in.data(); c < in.data() + in.size(); ++k) {
    p.position[k] = take(c);
    p.velocity[k] = take(c);
    p.angular_velocity[k] = take(c);
  }
}

ParticleStore Domain::gather_near(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const {
  std::vector<double> mine;
  for (size_t k = 0; k < n_owned; ++k)
    if (p.position[k].z >= zlo && p.position[k].z < zhi) pack_ghost(p, k, mine);
  ParticleStore out;
  if (!parallel()) {
    unpack_ghosts(mine, out);
    return out;
  }
  int n = static_cast<int>(mine.size());
  std::vector<int> counts(size_), displ(size_);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) displ[r] = total, total += counts[r];
  std::vector<double> all(total);
  MPI_Allgatherv(mine.data(), n, MPI_DOUBLE, all.data(), counts.data(), displ.data(), MPI_DOUBLE, comm_);
  unpack_ghosts(all, out);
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

std::vector<double> Domain::gather_to_root(const std::vector<double>& rows) const {
  if (!parallel()) return rows;
  int n = static_cast<int>(rows.size());
  std::vector<int> counts(size_), displ(size_);
  MPI_Gather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm_);
  int total = 0;
  for (int r = 0; r < size_; ++r) displ[r] = total, total += counts[r];
  std::vector<double> all(rank_ == 0 ? total : 0);
  MPI_Gatherv(rows.data(), n, MPI_DOUBLE, all.data(), counts.data(), displ.data(), MPI_DOUBLE, 0, comm_);
  return all;
}

}  // namespace granpack
