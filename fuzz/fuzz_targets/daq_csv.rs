//! The DAQ log reader on arbitrary bytes: an error or a log, never a panic;
//! a log it accepts has strictly increasing times and counts in range.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("daq.csv");
    if let Ok((log, _)) = spaghetti::recording::parse_daq(data, path, 10, 1000.0, 0.033) {
        assert!(log.time_s.windows(2).all(|w| w[1] > w[0]));
        assert!(log.load_count.iter().chain(&log.led_count).all(|c| (0.0..=1023.0).contains(c)));
        let _ = spaghetti::recording::sync::daq_edge(&log.time_s, &log.led_count);
    }
});
