// vgai's ns-3 kernel: the nodes, devices and trace sinks of one radio run, driven one vgai step
// at a time from Python (links/ns3/backend.py). Compiled by cppyy at first use; no Python
// callback per packet: every trace lands in C++ tables that Python reads per step as arrays.
//
// Frame identity: a frame is (sender j, step s). ns-3 keeps a Packet's uid through MAC/PHY
// copies and the channel's per-receiver copies, so every trace maps back to (j, s) by uid.
// Outcome of frame (j, s) at receiver i, first event wins:
//   RX_OK      the device handed it up (rx time; wifi: rx power and SNR from MonitorSnifferRx,
//              802.15.4: the PHY's SINR),
//   RX_BUSY    dropped because i was busy (receiving another frame, transmitting): collided,
//   RX_FAIL    preamble, header or payload failed to decode (SINR too low),
// and per frame: TX_END (time its transmission ended), MAC_DROP (the sender's MAC dropped it,
// e.g. its queue lifetime expired). A frame heard by nobody leaves no receiver event at all.
#pragma once
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "ns3/core-module.h"
#include "ns3/lr-wpan-module.h"
#include "ns3/mobility-module.h"
#include "ns3/network-module.h"
#include "ns3/propagation-module.h"
#include "ns3/wifi-module.h"

namespace vgai_ns3
{
using namespace ns3;

enum Kind : uint8_t
{
    NONE = 0,
    RX_OK = 1,
    RX_BUSY = 2,
    RX_FAIL = 3,
};

// drop reasons beyond ns-3's WifiPhyRxfailureReason values (which are all < 252)
constexpr uint8_t REASON_LR_DROP = 252;  // 802.15.4's PHY dropped it (ns-3 gives no reason)
constexpr uint8_t REASON_WEAK = 253;     // ended on the air and the receiver detected nothing
constexpr uint8_t REASON_DECODE = 254;   // the payload failed to decode (wifi RxError)
constexpr uint8_t REASON_MAC = 255;      // the sender's MAC dropped the frame

struct Outcome
{
    uint8_t kind = NONE;
    uint8_t reason = 0;  // ns-3's WifiPhyRxfailureReason (wifi) or 0
    double time = 0;
    float rxDbm = NAN;
    float snrDb = NAN;
};

struct Frame  // one MPDU; a message is one (wifi) or several (802.15.4 fragments)
{
    int32_t sender = -1;
    int32_t step = -1;
    double txEnd = -1;  // end of its transmission, -1 while queued or on the air
    bool macDropped = false;
};

class Kernel;

// one per node, so every trace knows whose it is without a Python callback
struct Listener
{
    Kernel* k;
    int32_t i;
    bool OnDeviceRx(Ptr<NetDevice>, Ptr<const Packet> p, uint16_t, const Address&);
    void OnSniffRx(Ptr<const Packet> p, uint16_t, WifiTxVector, MpduInfo, SignalNoiseDbm sn,
                   uint16_t);
    void OnPhyRxDrop(Ptr<const Packet> p, WifiPhyRxfailureReason r);
    void OnPpduDrop(Ptr<const WifiPpdu> ppdu, WifiPhyRxfailureReason r);
    void OnRxError(Ptr<const Packet> p, double snr);
    void OnTxEnd(Ptr<const Packet> p);
    void OnMacDrop(WifiMacDropReason r, Ptr<const WifiMpdu> mpdu);
    void OnMcpsIndication(lrwpan::McpsDataIndicationParams params, Ptr<Packet> p);
    void OnLrRxEnd(Ptr<const Packet> p, double sinr);
    void OnLrRxDrop(Ptr<const Packet> p);
    void OnLrMacDrop(Ptr<const Packet> p);
};

class Kernel
{
  public:
    Kernel(int32_t n, double ts, double maxLateS)
        : m_n(n), m_ts(ts), m_maxLate(maxLateS), m_listeners(n)
    {
        m_nodes.Create(n);
        MobilityHelper mob;
        mob.SetMobilityModel("ns3::ConstantPositionMobilityModel");
        mob.Install(m_nodes);
        for (int32_t i = 0; i < n; ++i)
        {
            m_listeners[i] = Listener{this, i};
            m_mob.push_back(m_nodes.Get(i)->GetObject<MobilityModel>());
        }
    }

    virtual ~Kernel() = default;

    // ---- wifi: 802.11 ad hoc, OFDM broadcast at one constant rate, CSMA/CA ----
    std::string SetupWifi(const std::string& standard, const std::string& mode, double txDbm,
                          double exponent, double refLossDb, double refDistM,
                          const std::string& fading, double nakagamiM, double sigmaDb,
                          int64_t stream)
    {
        WifiHelper wifi;
        if (standard == "80211a")
            wifi.SetStandard(WIFI_STANDARD_80211a);
        else if (standard == "80211g")
            wifi.SetStandard(WIFI_STANDARD_80211g);
        else if (standard == "80211p")
            wifi.SetStandard(WIFI_STANDARD_80211p);
        else
            return "standard " + standard + " is not one of 80211a, 80211g, 80211p";
        wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager", "DataMode",
                                     StringValue(mode), "ControlMode", StringValue(mode),
                                     "NonUnicastMode", StringValue(mode));
        std::string err;
        Ptr<PropagationLossModel> loss =
            BuildLoss(exponent, refLossDb, refDistM, fading, nakagamiM, sigmaDb, err);
        if (!loss)
            return err;
        Ptr<YansWifiChannel> channel = CreateObject<YansWifiChannel>();
        channel->SetPropagationLossModel(loss);
        channel->SetPropagationDelayModel(CreateObject<ConstantSpeedPropagationDelayModel>());
        YansWifiPhyHelper phy;
        phy.SetChannel(channel);
        phy.Set("TxPowerStart", DoubleValue(txDbm));
        phy.Set("TxPowerEnd", DoubleValue(txDbm));
        WifiMacHelper mac;
        mac.SetType("ns3::AdhocWifiMac");
        m_devices = wifi.Install(phy, mac, m_nodes);
        // fixed streams for every random variable (backoff, fading), so the fates depend on
        // RngSeed/RngRun only, not on how many ns-3 objects this process made before
        int64_t used = stream + wifi.AssignStreams(m_devices, stream);
        loss->AssignStreams(used);
        for (int32_t i = 0; i < m_n; ++i)
        {
            Ptr<WifiNetDevice> dev = DynamicCast<WifiNetDevice>(m_devices.Get(i));
            Listener* l = &m_listeners[i];
            dev->SetReceiveCallback(MakeCallback(&Listener::OnDeviceRx, l));
            Ptr<WifiPhy> p = dev->GetPhy();
            p->TraceConnectWithoutContext("MonitorSnifferRx", MakeCallback(&Listener::OnSniffRx, l));
            p->TraceConnectWithoutContext("PhyRxDrop", MakeCallback(&Listener::OnPhyRxDrop, l));
            p->TraceConnectWithoutContext("PhyRxPpduDrop", MakeCallback(&Listener::OnPpduDrop, l));
            p->TraceConnectWithoutContext("PhyTxEnd", MakeCallback(&Listener::OnTxEnd, l));
            p->GetState()->TraceConnectWithoutContext("RxError",
                                                      MakeCallback(&Listener::OnRxError, l));
            dev->GetMac()->TraceConnectWithoutContext("DroppedMpdu",
                                                      MakeCallback(&Listener::OnMacDrop, l));
            dev->GetMac()->GetTxop()->GetWifiMacQueue()->SetMaxDelay(Seconds(m_maxLate));
        }
        m_wifi = true;
        return "";
    }

    // ---- 802.15.4: LR-WPAN, O-QPSK 250 kbit/s at 2.4 GHz, unslotted CSMA/CA, no ACK ----
    std::string SetupLrWpan(double txDbm, double exponent, double refLossDb, double refDistM,
                            const std::string& fading, double nakagamiM, double sigmaDb,
                            int32_t maxPart, int64_t stream)
    {
        std::string err;
        Ptr<PropagationLossModel> loss =
            BuildLoss(exponent, refLossDb, refDistM, fading, nakagamiM, sigmaDb, err);
        if (!loss)
            return err;
        Ptr<SingleModelSpectrumChannel> channel = CreateObject<SingleModelSpectrumChannel>();
        channel->AddPropagationLossModel(loss);
        channel->SetPropagationDelayModel(CreateObject<ConstantSpeedPropagationDelayModel>());
        lrwpan::LrWpanSpectrumValueHelper svh;
        Ptr<SpectrumValue> psd = svh.CreateTxPowerSpectralDensity(txDbm, 11);
        int64_t used = stream;
        for (int32_t i = 0; i < m_n; ++i)
        {
            // built by hand as ns-3's lr-wpan examples do: the helper's Install leaves the
            // PHYs off the channel's receiver list in 3.44
            Ptr<lrwpan::LrWpanNetDevice> dev = CreateObject<lrwpan::LrWpanNetDevice>();
            uint8_t a16[2] = {(uint8_t)((i + 1) >> 8), (uint8_t)((i + 1) & 0xff)};
            Mac16Address addr;
            addr.CopyFrom(a16);
            dev->SetAddress(addr);
            dev->SetChannel(channel);
            m_nodes.Get(i)->AddDevice(dev);
            m_devices.Add(dev);
            used += dev->AssignStreams(used);
        }
        loss->AssignStreams(used);  // and the fading models chained behind it
        for (int32_t i = 0; i < m_n; ++i)
        {
            Ptr<lrwpan::LrWpanNetDevice> dev = DynamicCast<lrwpan::LrWpanNetDevice>(m_devices.Get(i));
            Listener* l = &m_listeners[i];
            dev->GetPhy()->SetTxPowerSpectralDensity(psd);
            dev->GetPhy()->SetMobility(m_mob[i]);
            dev->GetMac()->SetMcpsDataIndicationCallback(
                MakeCallback(&Listener::OnMcpsIndication, l));
            dev->GetPhy()->TraceConnectWithoutContext("PhyRxEnd", MakeCallback(&Listener::OnLrRxEnd, l));
            dev->GetPhy()->TraceConnectWithoutContext("PhyRxDrop", MakeCallback(&Listener::OnLrRxDrop, l));
            dev->GetPhy()->TraceConnectWithoutContext("PhyTxEnd", MakeCallback(&Listener::OnTxEnd, l));
            dev->GetMac()->TraceConnectWithoutContext("MacTxDrop", MakeCallback(&Listener::OnLrMacDrop, l));
        }
        m_maxPart = maxPart;
        m_wifi = false;
        return "";
    }


    // log-distance -> fading -> per-pair extra loss (terrain), as one chain
    Ptr<PropagationLossModel> BuildLoss(double exponent, double refLossDb, double refDistM,
                                        const std::string& fading, double nakagamiM,
                                        double sigmaDb, std::string& err)
    {
        Ptr<LogDistancePropagationLossModel> logd = CreateObject<LogDistancePropagationLossModel>();
        logd->SetAttribute("Exponent", DoubleValue(exponent));
        logd->SetAttribute("ReferenceLoss", DoubleValue(refLossDb));
        logd->SetAttribute("ReferenceDistance", DoubleValue(refDistM));
        Ptr<PropagationLossModel> last = logd;
        if (fading == "nakagami")
        {
            Ptr<NakagamiPropagationLossModel> nk = CreateObject<NakagamiPropagationLossModel>();
            nk->SetAttribute("m0", DoubleValue(nakagamiM));
            nk->SetAttribute("m1", DoubleValue(nakagamiM));
            nk->SetAttribute("m2", DoubleValue(nakagamiM));
            last->SetNext(nk);
            last = nk;
        }
        else if (fading == "shadowing")
        {
            std::ostringstream v;
            v << "ns3::NormalRandomVariable[Mean=0|Variance=" << sigmaDb * sigmaDb
              << "|Bound=" << 4 * sigmaDb << "]";
            Ptr<RandomPropagationLossModel> rnd = CreateObject<RandomPropagationLossModel>();
            rnd->SetAttribute("Variable", StringValue(v.str()));
            last->SetNext(rnd);
            last = rnd;
        }
        else if (fading != "none")
        {
            err = "fading " + fading + " is not one of none, nakagami, shadowing";
            return nullptr;
        }
        m_matrix = CreateObject<MatrixPropagationLossModel>();
        m_matrix->SetDefaultLoss(0);
        last->SetNext(m_matrix);
        return logd;
    }

    // terrain: `db` of extra loss on the pairs (recv[k], send[k]) for this step; the pairs of
    // the previous step go back to 0 dB
    void SetExtraLoss(int64_t m, const int64_t* recv, const int64_t* send, const double* db)
    {
        for (const auto& pr : m_lossPairs)
            m_matrix->SetLoss(m_mob[pr.first], m_mob[pr.second], 0, true);
        m_lossPairs.clear();
        for (int64_t k = 0; k < m; ++k)
        {
            m_matrix->SetLoss(m_mob[recv[k]], m_mob[send[k]], db[k], true);
            m_lossPairs.push_back({(int32_t)recv[k], (int32_t)send[k]});
        }
    }

    // ---- per step ----
    void SetPositions(const double* xyz)
    {
        for (int32_t i = 0; i < m_n; ++i)
            m_mob[i]->SetPosition(Vector(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]));
    }

    // frame (j, step) of `bytes` goes to the MAC at absolute time `at` (s), in `parts` MPDUs
    void Send(int32_t j, int32_t step, uint32_t bytes, double at)
    {
        Time delay = Seconds(at) - Simulator::Now();
        if (delay.IsNegative())
            delay = Seconds(0);
        Simulator::ScheduleWithContext(m_nodes.Get(j)->GetId(), delay, &Kernel::DoSend, this, j,
                                       step, bytes);
    }

    void SendMany(int64_t m, const int64_t* js, int32_t step, const int64_t* bytes,
                  const double* at)
    {
        for (int64_t k = 0; k < m; ++k)
            Send((int32_t)js[k], step, (uint32_t)bytes[k], at[k]);
    }

    void RunUntil(double t)
    {
        Simulator::Stop(Seconds(t) - Simulator::Now());
        Simulator::Run();
    }

    double Now() const
    {
        return Simulator::Now().GetSeconds();
    }

    // Fates at relay step t = step + 1 of frames (send[e], step) towards recv[e]:
    // code 1 delivered, 2 lost, 5 collided, 6 pending (in flight), 4 silent (never sent)
    // (vgai's LinkCode values); ns-3's drop reason, rx dBm and SNR / SINR dB where it gave them.
    void Resolve(int32_t step, int64_t e, const int64_t* recv, const int64_t* send,
                 uint8_t* code, uint8_t* reason, float* rxDbm, float* snrDb)
    {
        double now = Simulator::Now().GetSeconds();
        for (int64_t k = 0; k < e; ++k)
        {
            int32_t i = (int32_t)recv[k], j = (int32_t)send[k];
            code[k] = Fate(i, j, step, now, reason[k], rxDbm[k], snrDb[k]);
            if (code[k] == 6)
                m_pending.push_back({i, j, step});
        }
    }

    // Frames decided pending earlier whose fate is now known: arrivals (recv, send, step) into
    // the out arrays (capacity cap); returns how many arrived. The others that ended (lost,
    // collided, or still pending but sent before step `oldest`: too late to use) are counted in
    // LateLost().
    int64_t Late(int32_t oldest, int64_t cap, int64_t* recv, int64_t* send, int64_t* step)
    {
        double now = Simulator::Now().GetSeconds();
        int64_t m = 0;
        m_lateLost = 0;
        std::vector<Pending> keep;
        for (const Pending& p : m_pending)
        {
            uint8_t r;
            float a, b;
            uint8_t c = Fate(p.i, p.j, p.step, now, r, a, b);
            if (c == 6 && p.step >= oldest)
            {
                keep.push_back(p);
                continue;
            }
            if (c == 1 && m < cap)
            {
                recv[m] = p.i;
                send[m] = p.j;
                step[m] = p.step;
                ++m;
            }
            else
                ++m_lateLost;
        }
        m_pending.swap(keep);
        return m;
    }

    int64_t LateLost() const { return m_lateLost; }
    int64_t PendingCount() const { return (int64_t)m_pending.size(); }

    // forget frames older than `step` (they can no longer be resolved)
    void Forget(int32_t step)
    {
        for (auto it = m_frames.begin(); it != m_frames.end();)
        {
            if (it->second.step < step)
            {
                auto heard = m_heardBy.find(it->first);
                if (heard != m_heardBy.end())
                {
                    for (int32_t i : heard->second)
                        m_out.erase(it->first * (uint64_t)m_n + (uint64_t)i);
                    m_heardBy.erase(heard);
                }
                m_byStep.erase(Key(it->second.sender, it->second.step));
                it = m_frames.erase(it);
            }
            else
                ++it;
        }
    }

    // ---- called by the listeners ----
    Frame* FrameOf(Ptr<const Packet> p, uint64_t* uidOut)
    {
        auto it = m_frames.find(p->GetUid());
        if (it == m_frames.end())
            return nullptr;
        *uidOut = it->first;
        return &it->second;
    }

    void Mark(int32_t i, Ptr<const Packet> p, uint8_t kind, uint8_t reason, float rx, float nz)
    {
        uint64_t uid;
        Frame* f = FrameOf(p, &uid);
        if (!f || f->sender == i)
            return;
        auto [slot, fresh] = m_out.try_emplace(uid * (uint64_t)m_n + (uint64_t)i);
        if (fresh)
            m_heardBy[uid].push_back(i);  // so Forget erases only the receivers that heard it
        Outcome& o = slot->second;
        if (o.kind == RX_OK)
            return;  // a later drop trace of the same PPDU changes nothing
        if (kind == RX_OK || o.kind == NONE)
        {
            o.kind = kind;
            o.reason = reason;
            o.time = Simulator::Now().GetSeconds();
        }
        if (!std::isnan(rx))
            o.rxDbm = rx;
        if (!std::isnan(nz))
            o.snrDb = nz;
    }

    void MarkSinr(int32_t i, Ptr<const Packet> p, double sinr)
    {
        if (sinr > 0)
            Mark(i, p, NONE, 0, NAN, (float)(10 * std::log10(sinr)));
    }

    void TxEnded(Ptr<const Packet> p)
    {
        uint64_t uid;
        Frame* f = FrameOf(p, &uid);
        if (f)
            f->txEnd = Simulator::Now().GetSeconds();
    }

    void MacDropped(Ptr<const Packet> p)
    {
        uint64_t uid;
        Frame* f = FrameOf(p, &uid);
        if (f)
            f->macDropped = true;
    }

  protected:
    struct Pending
    {
        int32_t i, j, step;
    };

    static uint64_t Key(int32_t j, int32_t step)
    {
        return ((uint64_t)(uint32_t)step << 32) | (uint32_t)j;
    }

    void DoSend(int32_t j, int32_t step, uint32_t bytes)
    {
        std::vector<uint64_t>& uids = m_byStep[Key(j, step)];
        uint32_t part = m_wifi ? bytes : (uint32_t)m_maxPart;
        for (uint32_t left = bytes; left > 0 || uids.empty();)
        {
            uint32_t b = std::min(left, part);
            left -= b;
            Ptr<Packet> p = Create<Packet>(b);
            Frame f;
            f.sender = j;
            f.step = step;
            m_frames[p->GetUid()] = f;
            uids.push_back(p->GetUid());
            if (m_wifi)
                m_devices.Get(j)->Send(p, m_devices.Get(j)->GetBroadcast(), 0x88B5);
            else
            {
                lrwpan::McpsDataRequestParams params;
                params.m_srcAddrMode = lrwpan::SHORT_ADDR;
                params.m_dstAddrMode = lrwpan::SHORT_ADDR;
                params.m_dstPanId = 0;
                params.m_dstAddr = Mac16Address("ff:ff");
                params.m_msduHandle = (uint8_t)(m_handle++);
                params.m_txOptions = 0;  // broadcast: no ACK, no retries
                DynamicCast<lrwpan::LrWpanNetDevice>(m_devices.Get(j))
                    ->GetMac()
                    ->McpsDataRequest(params, p);
            }
            if (b == 0)
                break;
        }
    }

    // one part's code: 1 got it, 5 collided, 2 lost, 6 not decided yet
    uint8_t PartFate(uint64_t uid, int32_t i, double now, uint8_t& reason, float& rx, float& nz,
                     double& at)
    {
        const Frame& f = m_frames[uid];
        auto o = m_out.find(uid * (uint64_t)m_n + (uint64_t)i);
        if (o != m_out.end())
        {
            reason = o->second.reason;
            rx = o->second.rxDbm;
            nz = o->second.snrDb;
            at = o->second.time;
            if (o->second.kind == RX_OK)
                return 1;
            if (o->second.kind == RX_BUSY)
                return 5;
            if (o->second.kind == RX_FAIL)
                return 2;
        }
        if (f.macDropped)
        {
            reason = REASON_MAC;
            return 2;
        }
        // ended on the air more than a propagation time ago and i heard nothing: too weak
        if (f.txEnd >= 0 && f.txEnd + 1e-5 <= now)
        {
            reason = REASON_WEAK;
            return 2;
        }
        return 6;
    }

    // a message's code over its parts: delivered if every part got through; else the first
    // failed part's code (collided or lost) as soon as one fails; else pending
    uint8_t Fate(int32_t i, int32_t j, int32_t step, double now, uint8_t& reason, float& rx,
                 float& nz)
    {
        reason = 0;
        rx = NAN;
        nz = NAN;
        auto b = m_byStep.find(Key(j, step));
        if (b == m_byStep.end())
            return 4;
        bool pending = false;
        for (uint64_t uid : b->second)
        {
            uint8_t r = 0;
            float a = NAN, z = NAN;
            double at = 0;
            uint8_t c = PartFate(uid, i, now, r, a, z, at);
            if (!std::isnan(a))
            {
                rx = a;
                nz = z;
            }
            if (c == 5 || c == 2)
            {
                reason = r;
                return c;
            }
            pending |= c == 6;
        }
        return pending ? 6 : 1;
    }

    int32_t m_n;
    double m_ts, m_maxLate;
    NodeContainer m_nodes;
    NetDeviceContainer m_devices;
    std::vector<Listener> m_listeners;
    std::vector<Ptr<MobilityModel>> m_mob;
    Ptr<MatrixPropagationLossModel> m_matrix;
    std::vector<std::pair<int32_t, int32_t>> m_lossPairs;
    bool m_wifi = false;
    std::unordered_map<uint64_t, Frame> m_frames;
    std::unordered_map<uint64_t, std::vector<uint64_t>> m_byStep;
    int32_t m_maxPart = 100;
    uint32_t m_handle = 0;
    std::unordered_map<uint64_t, Outcome> m_out;
    std::unordered_map<uint64_t, std::vector<int32_t>> m_heardBy;
    std::vector<Pending> m_pending;
    int64_t m_lateLost = 0;
};

inline bool Listener::OnDeviceRx(Ptr<NetDevice>, Ptr<const Packet> p, uint16_t, const Address&)
{
    k->Mark(i, p, RX_OK, 0, NAN, NAN);
    return true;
}

inline void Listener::OnSniffRx(Ptr<const Packet> p, uint16_t, WifiTxVector, MpduInfo,
                                SignalNoiseDbm sn, uint16_t)
{
    k->Mark(i, p, NONE, 0, (float)sn.signal, (float)(sn.signal - sn.noise));
}

inline uint8_t BusyOrFail(WifiPhyRxfailureReason r)
{
    switch (r)
    {
    case RXING:
    case TXING:
    case BUSY_DECODING_PREAMBLE:
    case RECEPTION_ABORTED_BY_TX:
    case PREAMBLE_DETECTION_PACKET_SWITCH:
    case FRAME_CAPTURE_PACKET_SWITCH:
    case SIGNAL_DETECTION_ABORTED_BY_TX:
        return RX_BUSY;
    default:
        return RX_FAIL;
    }
}

inline void Listener::OnPhyRxDrop(Ptr<const Packet> p, WifiPhyRxfailureReason r)
{
    k->Mark(i, p, BusyOrFail(r), (uint8_t)r, NAN, NAN);
}

inline void Listener::OnPpduDrop(Ptr<const WifiPpdu> ppdu, WifiPhyRxfailureReason r)
{
    Ptr<const WifiPsdu> psdu = ppdu->GetPsdu();
    if (psdu)
        k->Mark(i, psdu->GetPacket(), BusyOrFail(r), (uint8_t)r, NAN, NAN);
}

inline void Listener::OnRxError(Ptr<const Packet> p, double)
{
    k->Mark(i, p, RX_FAIL, REASON_DECODE, NAN, NAN);
}

inline void Listener::OnTxEnd(Ptr<const Packet> p)
{
    k->TxEnded(p);
}

inline void Listener::OnMacDrop(WifiMacDropReason, Ptr<const WifiMpdu> mpdu)
{
    k->MacDropped(mpdu->GetPacket());
}


inline void Listener::OnMcpsIndication(lrwpan::McpsDataIndicationParams, Ptr<Packet> p)
{
    k->Mark(i, p, RX_OK, 0, NAN, NAN);
}

inline void Listener::OnLrRxEnd(Ptr<const Packet> p, double sinr)
{
    // 802.15.4's PHY reports the SINR of a reception, not its power
    k->MarkSinr(i, p, sinr);
}

inline void Listener::OnLrRxDrop(Ptr<const Packet> p)
{
    k->Mark(i, p, RX_FAIL, REASON_LR_DROP, NAN, NAN);
}

inline void Listener::OnLrMacDrop(Ptr<const Packet> p)
{
    k->MacDropped(p);
}

}  // namespace vgai_ns3
