//! iceoryx2 adapter (filled in by the runtime work): typed publishers that stamp and seal,
//! subscribers that keep the newest sample, and event-based wake-up.
